"""A fixed-seed corpus of generated bad input for each of the six input families.

The strategies are those of ``bench/fuzz.py`` (which runs a longer fuzz on demand): each
mutates valid files (worlds, configs, ``--set`` overrides, model files, CARMEN logs, ROS
bags). Every case must either succeed or end with a ``UserError`` (one sentence, exit status
2), and a failing command must leave its input files as they were.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import pytest

from paths import ROOT
from viewatlas.core.errors import UserError

sys.path.insert(0, str(ROOT / "bench"))
import fuzz

SEED = 14
"""The seed of the corpus: the same cases on every run."""

CORPUS = {"worlds": 60, "configs": 20, "set": 30, "models": 40, "logs": 50, "bags": 30}
"""Cases per family, chosen to keep the file under a minute on two cores."""


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding the small learnt model that the ``models`` cases mutate."""
    folder = tmp_path_factory.mktemp("fuzz-corpus")
    fuzz.base_model(folder)
    return folder


@pytest.mark.parametrize("family", list(CORPUS))
def test_every_generated_case_succeeds_or_is_one_user_error(
    family: str, corpus: Path, tmp_path: Path
) -> None:
    cases = fuzz.generate(family, CORPUS[family], SEED, corpus)
    assert len(cases) == CORPUS[family]
    outcomes: Counter[str] = Counter()
    failures = []
    for i, case in enumerate(cases):
        folder = tmp_path / str(i)
        folder.mkdir()
        try:
            outcomes[fuzz.run_case(case, folder)] += 1
        except Exception as exc:
            failures.append(f"case {i}: {type(exc).__name__}: {exc}"[:400])
    assert not failures, "\n".join(failures)
    # the corpus reaches both ends: some mutated inputs still work, most are refused
    assert outcomes["clean"] > 0


def test_the_corpus_is_the_same_for_the_same_seed(corpus: Path) -> None:
    first = fuzz.generate("logs", 5, SEED, corpus)
    again = fuzz.generate("logs", 5, SEED, corpus)
    other = fuzz.generate("logs", 5, SEED + 1, corpus)
    assert first == again
    assert first != other


def test_a_failing_command_that_changes_its_input_is_caught(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def spoils(case: fuzz.Case, folder: Path) -> None:
        (folder / case.target).write_text("half written")
        raise UserError("refused")

    monkeypatch.setitem(fuzz.RUNNERS, "worlds", spoils)
    case = fuzz.Case("worlds", {"world.toml": b"name = 'x'\n"}, "world.toml")
    with pytest.raises(fuzz.InputChanged):
        fuzz.run_case(case, tmp_path)


def test_an_exception_that_is_not_a_user_error_is_not_counted_clean(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def crashes(case: fuzz.Case, folder: Path) -> None:
        raise IndexError("list index out of range")

    monkeypatch.setitem(fuzz.RUNNERS, "logs", crashes)
    with pytest.raises(IndexError):
        fuzz.run_case(fuzz.Case("logs", {"log.clf": b""}, "log.clf"), tmp_path)

"""Output folders: one writer at a time, and no leftovers of a killed run.

A job writes its outputs into one folder (``--out``). :func:`output_folder` holds that folder
for the job's lifetime:

- it takes an exclusive lock on the folder itself (``flock`` on the directory, so no lock file
  is left behind; the kernel drops the lock when the process ends, even on SIGKILL). A second
  process that asks for the same folder is refused with one sentence;
- it removes the temporary files that :func:`viewatlas.core.atomic.atomic_path` leaves when a
  process is killed between creating one and renaming it onto its target
  (``.model.k3j9x_2a.tmp.json``). A live writer's temporaries cannot be removed by mistake:
  the lock is taken first.

Example:
    >>> import pathlib, tempfile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / ".model.abcd1234.tmp.json").write_text("")  # a killed run's leftover
    >>> with output_folder(folder) as removed:
    ...     [p.name for p in removed]
    ['.model.abcd1234.tmp.json']
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
from collections.abc import Iterator
from pathlib import Path

from viewatlas.core.errors import UserError

_TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp(\.[^.]+)?$")
"""The names :func:`~viewatlas.core.atomic.atomic_path` gives its temporary files:
``.{stem}.{8 random characters}.tmp{suffix}`` (``tempfile.mkstemp``'s random part)."""


class FolderBusyError(UserError):
    """Another process is writing into the output folder."""


def stale_temporaries(folder: Path) -> list[Path]:
    """The temporary files of interrupted atomic writes in ``folder`` (not its subfolders)."""
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file() and _TEMPORARY.match(p.name))


@contextlib.contextmanager
def output_folder(folder: Path | str) -> Iterator[list[Path]]:
    """Hold ``folder`` as this process's output folder; yield the stale temporaries removed.

    The folder is created if needed. The lock is released when the block ends (or the process
    does).

    Raises:
        FolderBusyError: another process holds the folder.
        UserError: the folder cannot be created or opened.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise UserError(f"cannot use {folder} as the output folder: {exc.strerror}.") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            raise FolderBusyError(
                f"another viewatlas run is writing into {folder}; wait for it to end or "
                "choose another --out."
            ) from None
        removed = stale_temporaries(folder)
        for path in removed:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        yield removed
    finally:
        os.close(fd)  # closing the descriptor releases the lock

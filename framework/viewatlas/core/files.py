"""Reading a user's file: its text, or one sentence saying why it cannot be had.

Writing is :mod:`viewatlas.core.atomic`'s job; this is the other direction, shared by every
reader of a user's file (configs, model files, reference trajectories, command scripts) so
that a missing or unreadable file reads the same everywhere.
"""

from __future__ import annotations

from pathlib import Path

from viewatlas.core.errors import UserError
from viewatlas.core.limits import MAX_TEXT_BYTES, check_size


def read_text(path: Path, what: str, error: type[UserError], *, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the file at ``path``.

    Args:
        path: the file.
        what: how the message names it (``"model file"``).
        error: the :class:`~viewatlas.core.errors.UserError` to raise.
        limit: the largest size read, in bytes (checked before reading).

    Raises:
        UserError: ``error("{what} {path} does not exist.")``, ``"... is N MiB; the limit is
            M MiB."``, or ``"... cannot be read: {reason}."`` for a file that is not readable
            UTF-8 text.
    """
    try:
        check_size(path.stat().st_size, limit, f"{what} {path}", error)
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{what} {path} cannot be read: {exc}.") from None


__all__ = ["read_text"]

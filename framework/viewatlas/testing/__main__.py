"""``python -m viewatlas.testing NAME``: run the conformance kit on a registered plugin."""

from __future__ import annotations

import sys

from viewatlas.core.errors import UserError
from viewatlas.testing.report import run_cli


def main(argv: list[str] | None = None) -> int:
    """Check the plugin named by the one argument; return the exit status.

    0 when every check passed or was skipped, 1 when one failed, 2 for a name nothing
    registers (or a wrong command line).
    """
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0].startswith("-"):
        print(
            "usage: python -m viewatlas.testing NAME  (e.g. range1d, sensor:range1d)",
            file=sys.stderr,
        )
        return 2
    try:
        return run_cli(args[0], sys.stdout)
    except UserError as exc:
        print(f"viewatlas.testing: error: {exc}", file=sys.stderr)
        return exc.exit_status


if __name__ == "__main__":
    sys.exit(main())

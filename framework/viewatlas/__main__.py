"""``python -m viewatlas``: the ``viewatlas`` command line (what a sweep's cells run)."""

from viewatlas.cli import main

raise SystemExit(main())

"""``python -m midas``: the ``midas`` console script."""

from midas.cli import main

raise SystemExit(main())

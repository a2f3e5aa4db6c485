"""``python -m midas.cli``: the ``midas`` console script."""

from midas.cli import main

raise SystemExit(main())

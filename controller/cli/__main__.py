"""``python -m controller.cli``: the ``ddtv`` command (the benchmarks and tests start it so)."""

from controller.cli import main

raise SystemExit(main())

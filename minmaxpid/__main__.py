"""``python -m minmaxpid``: the command line of :mod:`minmaxpid.cli`."""

from minmaxpid.cli import main

raise SystemExit(main())

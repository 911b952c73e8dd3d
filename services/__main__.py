"""``python -m services`` is the ``zencomp`` command line."""

from services.cli import main

raise SystemExit(main())

"""``python -m services`` is the ``zencomp`` command line."""

from services.cli.main import main

raise SystemExit(main())

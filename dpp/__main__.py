"""``python -m dpp``: the command-line interface (see ``dpp.cli``)."""

from dpp.cli import main

raise SystemExit(main())

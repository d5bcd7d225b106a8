"""``python -m mssbcr ...``: the same as the ``mssbcr`` command."""

from .cli import main

raise SystemExit(main())

"""``python -m letvic`` runs the command-line interface."""

from letvic.cli import main

raise SystemExit(main())

"""``python -m ndoarm.cli``: ndoctl (``record start`` runs its recorder this way)."""

from ndoarm.cli import main

raise SystemExit(main())

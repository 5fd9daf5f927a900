"""``python -m mergeproof``: the same as the ``mergeproof`` command."""

from mergeproof.verify.cli import main

raise SystemExit(main())

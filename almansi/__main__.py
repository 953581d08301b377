"""``python -m almansi``: see :mod:`almansi.cli`."""
from .cli import main

raise SystemExit(main())

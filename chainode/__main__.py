"""``python -m chainode``: the ``chainode`` command."""

import sys

from .cli import main

sys.exit(main())

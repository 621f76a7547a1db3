"""``python -m dynalab``: the dynalab command."""

import sys

from .cli import main

sys.exit(main())

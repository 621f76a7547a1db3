"""``python -m dynalab``: the dynalab command."""

import sys

try:
    from .cli import EXIT_INTERRUPTED, main
except KeyboardInterrupt:  # Ctrl-C while the modules load: as inside main, one line
    from .i18n import _

    print(_("dynalab: interrupted"), file=sys.stderr)
    sys.exit(130)

sys.exit(main())

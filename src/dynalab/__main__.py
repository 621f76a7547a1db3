"""``python -m dynalab``: the dynalab command."""

import sys

try:
    from .cli import EXIT_INTERRUPTED, main
except KeyboardInterrupt:  # Ctrl-C while the modules load: as inside main, one line
    try:  # (in the environment's language: --lang is read by main, not reached)
        from .i18n import _

        message = _("dynalab: interrupted")
    except BaseException:  # interrupted again, or the catalog half-loaded
        message = "dynalab: interrupted"
    print(message, file=sys.stderr)
    sys.exit(130)

sys.exit(main())

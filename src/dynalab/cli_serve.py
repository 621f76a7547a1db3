"""``dynalab serve``: the browser lab (`dynalab.lab`) on uvicorn."""

from __future__ import annotations

import os
import sys

from .cli_common import CliError
from .i18n import _


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def cmd_serve(args) -> int:
    """``dynalab serve``: the browser lab on uvicorn (`dynalab.lab`)."""
    import socket

    if not 1 <= args.port <= 65535:
        raise CliError(_("--port: expected a port from 1 to 65535, got {port}")
                       .format(port=args.port))
    if args.models is not None and not os.path.isdir(args.models):
        raise CliError(_("--models: {folder!r} is not a folder").format(folder=args.models))
    try:
        import uvicorn

        from .lab.app import create_app
    except ImportError as exc:
        raise CliError(_("dynalab serve needs the package {package} (pip install "
                         "'dynalab[lab]', or on Debian: apt install python3-starlette "
                         "python3-uvicorn)").format(package=getattr(exc, "name", None) or str(exc))
                       ) from None
    try:  # a clear line now, not uvicorn's log after start-up
        family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((args.host.strip("[]"), args.port))
    except OSError as exc:
        raise CliError(_("--host {host} --port {port}: cannot listen there ({reason})")
                       .format(host=args.host, port=args.port, reason=exc.strerror or exc)
                       ) from None
    app = create_app(args.models)
    for file, why in app.state.catalog.skipped:
        print(_("dynalab: warning: --models: {file} left out: {why}")
              .format(file=file, why=why), file=sys.stderr)
    if not _is_loopback(args.host):
        print(_("dynalab: warning: --host {host} lets other computers on the network use "
                "this lab (no password); use it only on a classroom network")
              .format(host=args.host), file=sys.stderr)
    shown = f"[{args.host}]" if ":" in args.host else args.host
    print(_("dynalab lab: http://{host}:{port}/  (Ctrl-C to stop)")
          .format(host=shown, port=args.port), flush=True)
    uvicorn.run(app, host=args.host.strip("[]"), port=args.port, log_level="warning")
    return 0

"""``python -m dynalab.lab.worker FD``: a lab worker process (see `dynalab.lab.budget`)."""

import os
import signal
import sys
from multiprocessing.connection import Connection

from .budget import serve_worker

if __name__ == "__main__":
    # Ctrl-C on `dynalab serve` reaches the whole process group: the server stops its
    # workers itself (no traceback from each), and a worker whose server is gone ends at EOF
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # stdout belongs to the server's log: nothing of ours goes there
    os.dup2(2, 1)
    serve_worker(Connection(int(sys.argv[1])))

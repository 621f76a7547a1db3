"""``python -m dynalab.lab.worker FD``: a lab worker process (see `dynalab.lab.budget`)."""

import os
import signal
import sys
from multiprocessing.connection import Connection

from .budget import _worker_main

if __name__ == "__main__":
    # Ctrl-C on `dynalab serve` reaches the whole process group: the server stops its
    # workers itself (no traceback from each), and a worker whose server is gone ends at EOF
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # stdout belongs to the server's log: nothing of ours goes there
    os.dup2(2, 1)
    _worker_main(Connection(int(sys.argv[1])))

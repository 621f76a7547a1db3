"""``python -m dynalab.lab.worker FD``: a lab worker process (see `dynalab.lab.budget`)."""

import os
import sys
from multiprocessing.connection import Connection

from .budget import _worker_main

if __name__ == "__main__":
    # stdout belongs to the server's log: nothing of ours goes there
    os.dup2(2, 1)
    _worker_main(Connection(int(sys.argv[1])))

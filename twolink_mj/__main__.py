"""``python -m twolink_mj``: the same as the ``twolink`` command."""

import atexit
import os
import sys

from twolink_mj import signals
from twolink_mj.cli.main import main

code = main()
if signals.received() is not None:
    # A KeyboardInterrupt that a native module caught inside its own PyRun_String (mujoco's
    # pybind11 init, interrupted while it loads) sets CPython's sticky "unhandled interrupt"
    # flag; under ``-m`` the interpreter then ends by SIGINT whatever ``code`` says. The run is
    # over and its files are written: run the exit handlers and end with ``code`` here.
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
    os._exit(code)
raise SystemExit(code)

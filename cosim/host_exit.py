"""Ending a process that hosted the plant's Python FMU (RobotPlant).

PythonFMU's export libraries (pythonfmu for FMI 2, pythonfmu3 for FMI 3) read freed memory when the process
exits: a global allocated at the first instantiation (``CppfmuInstantiateSlave``) is freed by the C exit
handlers, and the library's destructor ``finalizePythonInterpreter`` then reads it (valgrind: "Invalid read
... inside a block of size 128 free'd" by ``__run_exit_handlers``, both builds, one instance, a Python host).
Now and then that corrupts the heap and the process aborts with "corrupted double-linked list" after all its
work is done (seen twice in CI, in tests/test_fmu_plant.py's worker).

:func:`exit_after_hosting` ends such a process without the C exit handlers: Python's own exit functions run
(temporary folders, helper processes), the standard streams are flushed, then ``os._exit``. Every result
must be written and every file closed before it is called.
"""
from __future__ import annotations

import atexit
import logging
import os
import sys
from typing import NoReturn


def exit_after_hosting(code: int) -> NoReturn:
    """Run Python's exit functions, flush the standard streams and end the process with ``code`` (module
    docstring: skips the C exit handlers, in which PythonFMU's export library reads freed memory)."""
    try:
        atexit._run_exitfuncs()
        logging.shutdown()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed or broken stream: nothing more can be written there
                pass
        os._exit(code)

"""``python -m idapbc`` and the ``idapbc`` command: the command-line interface, in a process of its own."""

import gc
import sys

# Building a scenario allocates millions of objects (SymPy's expressions, numba's typing tables), few of them in
# cycles; with CPython's default thresholds (700, 10, 10) the cyclic collector runs hundreds of times over a short
# command, a visible share of its time.  The command owns its process, so the youngest generation is collected
# every 50,000 allocations (the older generations keep their default ratios): a handful of collections per command.
GC_THRESHOLDS = (50_000, 20, 10)


def entry() -> int:
    """The command line (``idapbc.cli.main``) with the process's collector thresholds set for it.

    A reader that closes the pipe early (``idapbc run NAME --json | head -3``) ends the command quietly, with the
    shell's status for a broken pipe (128 + SIGPIPE), not with a traceback."""
    gc.set_threshold(*GC_THRESHOLDS)
    from idapbc.cli import main

    try:
        status = main()
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)  # Python flushes stdout again at exit: point it at nothing
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(entry())

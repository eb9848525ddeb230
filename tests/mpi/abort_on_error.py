"""For the scripts under mpiexec here: an uncaught error on one rank ends every rank instead of leaving them waiting."""

import sys


def abort_on_error(comm) -> None:
    """Make an uncaught exception print and then call ``comm.Abort(1)``."""
    hook = sys.excepthook

    def abort(*error):
        hook(*error)
        comm.Abort(1)

    sys.excepthook = abort

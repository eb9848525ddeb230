"""Thread count of the parallel kernels (Numba) and of MKL (Pardiso), set together; OpenBLAS kept on one thread."""

import ctypes

import numba

from pycpm.case.errors import CaseError


def available_threads() -> int:
    return numba.config.NUMBA_NUM_THREADS


def check_threads(threads: int) -> None:
    """Refuse a thread count this machine cannot give, naming the --threads option."""
    if not 1 <= threads <= available_threads():
        raise CaseError("--threads", threads, f"must be between 1 and {available_threads()} on this machine")


def set_threads(threads: int) -> None:
    """Use ``threads`` threads in every Numba kernel and, where pypardiso imports, in MKL."""
    check_threads(threads)
    numba.set_num_threads(threads)
    try:
        from pypardiso.scipy_aliases import pypardiso_solver
    except ImportError:
        return
    pypardiso_solver.libmkl.MKL_Set_Num_Threads(ctypes.c_int(threads))


def keep_blas_single_threaded() -> None:
    """Run the OpenBLAS libraries NumPy and SciPy load (and PyAMG's Krylov loops call) on one thread.

    Their vector operations gain nothing from threads, and their idle threads spin: on the
    2D dam break at 5.1x10^4 particles and 2 threads the stages after each AMG solve took
    0.100-0.116 s a step with OpenBLAS on 2 threads, 0.051-0.057 s with it on one (one
    Numba thread: 0.085 s).
    """
    from threadpoolctl import ThreadpoolController

    ThreadpoolController().select(internal_api="openblas").limit(limits=1)

"""The process settings the step runs under: the thread count of the parallel kernels (Numba) and of MKL
(Pardiso), set together; OpenBLAS kept on one thread; freed memory kept for the next step's arrays; the
number of MPI processes a launcher started."""

import ctypes
import ctypes.util
import os
import sys

import numba


#: What MPI launchers set in each process they start: Open MPI's mpiexec, MPICH's Hydra (and Intel MPI), Slurm's
#: srun (per job step: SLURM_NTASKS is the allocation's, set also for a single process in a batch job).
LAUNCHER_SIZES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS")
#: The same launchers' rank of each process.
LAUNCHER_RANKS = ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "SLURM_PROCID")


def launched_processes() -> int:
    """How many processes the MPI launcher that started this one started (1 without a launcher).

    Read from the launcher's environment, so that a run started by ``mpiexec`` is told apart without
    importing MPI.
    """
    for name in LAUNCHER_SIZES:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 1


def launched_rank() -> int:
    """This process's rank among those its MPI launcher started (0 without a launcher)."""
    for name in LAUNCHER_RANKS:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 0


def available_threads() -> int:
    return numba.config.NUMBA_NUM_THREADS


class ThreadCountError(ValueError):
    """A thread count this machine cannot give; the message says which counts it can."""


def check_threads(threads: int) -> None:
    """Refuse a thread count this machine cannot give."""
    if not 1 <= threads <= available_threads():
        raise ThreadCountError(f"must be between 1 and {available_threads()} on this machine")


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

    Their vector operations gain nothing from threads, and their idle threads spin beside Numba's,
    slowing the stages after each AMG solve (docs/performance.md, third run: other stages).
    """
    from threadpoolctl import ThreadpoolController

    ThreadpoolController().select(internal_api="openblas").limit(limits=1)


#: glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4


def keep_freed_memory() -> None:
    """Keep the memory of freed arrays in the heap for the next step's (glibc only; elsewhere nothing).

    By default glibc maps allocations above its mmap threshold (128 kB, raised up to 32 MB as
    larger blocks are freed) afresh and trims freed heap back to the system, so each step's
    per-pair arrays (tens of MB at 10^5 particles) are faulted in and zeroed by the kernel page
    by page again. With mapping switched off (M_MMAP_MAX = 0) and no trimming, every allocation
    comes from the heap and reuses what the last step freed; the process keeps its largest heap
    until it ends. A threshold alone (32 MB) is not enough: glibc maps every allocation above it,
    such as the per-pair gradient of the 3D dam break at 10^5 particles (68 MB). The page faults
    and system time this saves, and the peak memory: docs/performance.md (the Taylor fit's sizes
    as constants; neighbour search on cells of r_e / 2).
    """
    if not sys.platform.startswith("linux"):
        return
    name = ctypes.util.find_library("c")
    if name is None:
        return
    libc = ctypes.CDLL(name)
    if not hasattr(libc, "mallopt"):  # Not glibc (e.g. musl)
        return
    libc.mallopt(_M_MMAP_MAX, 0)
    libc.mallopt(_M_TRIM_THRESHOLD, 2**31 - 1)

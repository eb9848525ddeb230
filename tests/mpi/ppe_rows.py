"""Under mpiexec: each rank solves its block of rows of a saved PPE system with each PETSc solver.

Usage: ``mpiexec -n N python ppe_rows.py SYSTEM.npz OUT.npz``. The rows are split into N
consecutive blocks as ``numpy.array_split`` splits them; rank 0 saves, per solver, the gathered
solution and the iterations.
"""

import sys

import numpy as np
import scipy.sparse
from mpi4py import MPI

from pycpm.linalg import available_solvers, get_solver

system = np.load(sys.argv[1])
matrix = scipy.sparse.csr_matrix((system["data"], system["indices"], system["indptr"]), shape=tuple(system["shape"]))
rhs = system["rhs"]
comm = MPI.COMM_WORLD
blocks = np.array_split(np.arange(matrix.shape[0]), comm.size)
first, last = blocks[comm.rank][0], blocks[comm.rank][-1] + 1
results = {}
for name in [name for name in available_solvers() if name.startswith("petsc-")]:
    solver = get_solver(name)
    x = solver.solve_rows(matrix[first:last], rhs[first:last], first)
    pieces = comm.gather(x, root=0)
    if comm.rank == 0:
        results[name] = np.concatenate(pieces)
        results[f"{name}_iterations"] = np.array(solver.iterations)
if comm.rank == 0:
    np.savez(sys.argv[2], ranks=comm.size, **results)

#!/usr/bin/env sh
# `make setup-mpi`: MPI, PETSc (with hypre and MUMPS), mpi4py and petsc4py for the virtual environment.
#
# - MPI and PETSc from Debian's packages (openmpi-bin, libpetsc-real-dev): built with hypre and
#   MUMPS, installed in about a minute. Installed only where PETSC_DIR does not exist yet; as root,
#   or through sudo.
# - mpi4py from PyPI (its wheel loads the system's MPI).
# - petsc4py from PyPI's source of the release that matches that PETSc, compiled against it without
#   optimisation (-O0): half a minute instead of four; petsc4py only passes the calls on to PETSc.
set -eu
VENV=${VENV:-.venv}
PETSC_DIR=${PETSC_DIR:-/usr/lib/petscdir/petsc-real}
export PETSC_DIR

if [ ! -d "$PETSC_DIR" ]; then
    if ! command -v apt-get >/dev/null 2>&1; then
        echo "setup-mpi: PETSC_DIR=$PETSC_DIR does not exist and this machine has no apt-get;" \
             "install PETSc (with hypre and MUMPS) and MPI, then run again with PETSC_DIR set" >&2
        exit 1
    fi
    SUDO=""
    if [ "$(id -u)" != 0 ]; then
        command -v sudo >/dev/null 2>&1 || { echo "setup-mpi: installing PETSc needs root or sudo" >&2; exit 1; }
        SUDO=sudo
    fi
    $SUDO apt-get update -qq
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        libpetsc-real-dev openmpi-bin >/dev/null
fi

header="$PETSC_DIR/include/petscversion.h"
version=$(awk '/define PETSC_VERSION_(MAJOR|MINOR|SUBMINOR) /{v = v (v == "" ? "" : ".") $3} END{print v}' "$header")
if [ -z "$version" ]; then
    echo "setup-mpi: no PETSc version in $header; set PETSC_DIR to a PETSc installation" >&2
    exit 1
fi
command -v mpiexec >/dev/null 2>&1 || echo "setup-mpi: warning: no mpiexec on PATH (runs over ranks need one)" >&2
echo "setup-mpi: PETSc $version in $PETSC_DIR"

"$VENV/bin/python" -m pip install --quiet setuptools wheel "mpi4py>=3.1"
CFLAGS=-O0 "$VENV/bin/python" -m pip install --quiet --no-build-isolation "petsc4py==$version"
"$VENV/bin/python" -m pip install --quiet -e ".[test,pardiso,mpi]"
"$VENV/bin/python" -c "from petsc4py import PETSc; from mpi4py import MPI; print('setup-mpi: petsc4py', PETSc.Sys.getVersion(), 'on', MPI.Get_library_version().splitlines()[0])"

"""Particle snapshots as VTK unstructured grids (.vtu, or .pvtu of pieces) with a .pvd index for ParaView."""

import os
import shutil
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
from pyevtk.hl import pointsToVTK
from pyevtk.vtk import VtkGroup, VtkParallelFile, VtkPUnstructuredGrid

from pycpm.particles import ParticleSet


class SnapshotWriter:
    """Writes ``particles_NNNNNN.vtu`` files (or, for a run over MPI processes, ``particles_NNNNNN.pvtu`` of one
    piece per process in ``particles_NNNNNN/``, each piece written by its process) and keeps ``particles.pvd``
    listing them."""

    def __init__(self, directory: Path, atmospheric_pressure: float, written: list | None = None):
        """``written``: the (file, time) entries of a run being continued, whose numbering goes on."""
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.atmospheric_pressure = atmospheric_pressure
        self.written: list[tuple[str, float]] = list(written or [])

    def write(self, particles: ParticleSet, time: float) -> Path:
        """The snapshot of ``particles`` at ``time``, one ``.vtu``."""
        name = f"particles_{len(self.written):06d}"
        self._clear_other_kind(name, parallel=False)
        final = write_piece(self.directory / name, particles, slice(None), self.atmospheric_pressure)
        return self._listed(final, time)

    def write_parallel(self, particles: ParticleSet, time: float, processes: int, write_pieces) -> Path:
        """The snapshot at ``time`` of a run over ``processes`` MPI processes: ``write_pieces(folder)`` has each
        process write its own particles as ``folder/rank_K.vtu`` (:func:`write_piece`), and a parallel file over
        those pieces, which ParaView reads as one data set, lists them (its arrays named as ``particles``')."""
        name = f"particles_{len(self.written):06d}"
        self._clear_other_kind(name, parallel=True)
        (self.directory / name).mkdir(exist_ok=True)
        write_pieces(self.directory / name)
        final = self._parallel(name, [f"{name}/rank_{k}.vtu" for k in range(processes)], particles)
        return self._listed(final, time)

    def _listed(self, final: Path, time: float) -> Path:
        self.written.append((final.name, time))
        self._write_index()
        return final

    def _clear_other_kind(self, name: str, parallel: bool) -> None:
        """Remove snapshot ``name`` of the other kind (a restart on another process count rewriting it)."""
        if parallel:
            (self.directory / f"{name}.vtu").unlink(missing_ok=True)
        else:
            (self.directory / f"{name}.pvtu").unlink(missing_ok=True)
            shutil.rmtree(self.directory / name, ignore_errors=True)

    def _parallel(self, name: str, sources: list[str], particles: ParticleSet) -> Path:
        """``name.pvtu`` over the pieces ``sources`` (paths relative to it)."""
        temporary = self.directory / f".{name}.tmp"
        grid = VtkParallelFile(str(temporary), VtkPUnstructuredGrid)
        grid.openGrid()
        grid.openData("PPoint", scalars="pressure", vectors="velocity")
        for key, values in _point_data(particles, slice(0, 0), self.atmospheric_pressure).items():
            columns = values if isinstance(values, tuple) else (values,)
            grid.addHeader(key, dtype=columns[0].dtype, ncomp=len(columns))
        grid.closeData("PPoint")
        grid.openElement("PPoints")
        grid.addHeader("points", dtype=np.dtype(np.float64), ncomp=3)
        grid.closeElement("PPoints")
        for source in sources:
            grid.addPiece(source=source)
        grid.closeGrid()
        grid.save()
        final = self.directory / f"{name}.pvtu"
        os.replace(f"{temporary}.pvtu", final)
        return final

    def _write_index(self) -> None:
        temporary = self.directory / ".particles.tmp"
        group = VtkGroup(str(temporary))
        for name, time in self.written:
            group.addFile(filepath=str((self.directory / name).resolve()), sim_time=time)
        group.save()
        os.replace(f"{temporary}.pvd", self.directory / "particles.pvd")


def write_piece(path: Path, particles: ParticleSet, rows, atmospheric_pressure: float) -> Path:
    """The particles ``rows`` as ``path.vtu`` (written beside it, then moved into place)."""
    temporary = path.with_name(f".{path.name}.tmp")
    pointsToVTK(str(temporary), *_points(particles, rows), data=_point_data(particles, rows, atmospheric_pressure))
    os.replace(f"{temporary}.vtu", f"{path}.vtu")
    return path.with_suffix(".vtu")


def _vector(values: np.ndarray) -> tuple:
    columns = [np.ascontiguousarray(values[:, a]) for a in range(values.shape[1])]
    if len(columns) == 2:
        columns.append(np.zeros(len(values)))
    return tuple(columns)


def _points(particles: ParticleSet, rows) -> tuple:
    return _vector(particles.position[rows])


def _point_data(particles: ParticleSet, rows, atmospheric_pressure: float) -> dict:
    """The arrays of a snapshot of the particles ``rows``, by name (a vector as its three columns)."""
    pressure = particles.pressure[rows]
    return {
        "velocity": _vector(particles.velocity[rows]),
        "pressure": np.ascontiguousarray(pressure - atmospheric_pressure),
        "absolute_pressure": np.ascontiguousarray(pressure),
        "density": np.ascontiguousarray(particles.density[rows]),
        "mass": np.ascontiguousarray(particles.mass[rows]),
        "kind": particles.kind[rows].astype(np.int32),
        "fluid": particles.fluid[rows].astype(np.int32),
        "wall": particles.wall[rows].astype(np.int32),
        "normal": _vector(particles.normal[rows]),
    }


def read_snapshot(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a snapshot written here (VTK XML, raw appended data with UInt64 headers; a ``.pvtu``: its
    pieces one after another), by name; ``points`` is (n, 3)."""
    path = Path(path)
    if path.suffix == ".pvtu":
        sources = [piece.get("Source") for piece in ElementTree.parse(path).iter("Piece")]
        pieces = [read_snapshot(path.parent / source) for source in sources]
        return {name: np.concatenate([piece[name] for piece in pieces]) for name in pieces[0]}
    raw = path.read_bytes()
    head, _, appended = raw.partition(b'<AppendedData encoding="raw">')
    data = appended[appended.index(b"_") + 1 :]
    header = ElementTree.fromstring(head.decode() + "</VTKFile>")
    types = {"Float64": np.float64, "Int32": np.int32, "UInt8": np.uint8, "Int64": np.int64}
    arrays = {}
    for array in header.iter("DataArray"):
        start = int(array.get("offset"))
        size = int(np.frombuffer(data[start : start + 8], np.uint64)[0])
        values = np.frombuffer(data[start + 8 : start + 8 + size], types[array.get("type")])
        components = int(array.get("NumberOfComponents", "1"))
        arrays[array.get("Name")] = values.reshape(-1, components) if components > 1 else values
    return arrays

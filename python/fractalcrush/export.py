"""VTK files of a sample, and of a run over stress, for ParaView and every tool that reads VTK.

A fractured sample is an unstructured grid: one cell per grain in the sample, a triangle
(``VTK_TRIANGLE``) in the plane and a tetrahedron (``VTK_TETRA``) in the block, with

- points in the units of the figures: in the plane the grid of unit area (the initial
  triangles' equal side is ``d0 = 1 / sqrt(i j)``, the grid ``[0, i d0] × [0, j d0]``, ``z =
  0``); in the block the side of a cube (the block ``[0, i] × [0, j] × [0, k]``);
- cell data ``size_order`` (``r``: splits since the initial grid, int32), ``coordination``
  (the co-ordination number ``C`` of eq. (1), uint32), ``material`` (index in
  `Sample.materials`, uint8) and ``increment`` (the stress increment whose fracture pass made
  the grain, 0 for the initial grid and splits made by hand before the compression, int32);
- field data: ``stress`` (σ of the last increment, stress unit; 0 before any), ``TimeValue``
  (σ/σ0, which VTK's XML readers take as the time of the file), ``increment`` (increments
  applied), ``grid``, ``materials`` (one row ``(m, a, σ0)`` of eq. (1) per material),
  ``seed``, ``initial_survival``, ``factor`` and ``tolerance``. The formulation's names
  (sampler, strength, stepping, boundary) are words, which meshio's field data cannot hold:
  `Sample.parameters` has them.

Voids and discarded elements are not cells: only the grains in the sample (`Sample.leaves`).
Each grain has points of its own (three or four): the grains are separate particles, and
merging their shared corners would sort every vertex of the sample, which costs more than the
compression did (ParaView's "Clean to Grid" merges them where a filter needs it).

- `to_meshio` gives the grid as a `meshio.Mesh` (every format meshio writes is one call away);
- `write_vtu` writes it as a binary ``.vtu`` (VTK's XML unstructured grid) through meshio;
- `write_series` writes the sample after each of chosen increments as a time series, time =
  σ/σ0: ``.vtkhdf``, one HDF5 file in VTK's VTKHDF format (an ``UnstructuredGrid`` with
  ``Steps``, written with h5py as VTK's own examples do) or ``.pvd``, a ParaView collection of
  one ``.vtu`` per frame in a folder beside it. It streams: one frame in memory at a time.

Every file is written under a temporary name beside its final one and renamed when complete,
so a failed or interrupted export never leaves a partial file under the final name. meshio and
h5py come with the ``fractalcrush[vtk]`` extra.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ._files import tmp_name
from .history import check_increments

if TYPE_CHECKING:
    import meshio

    from .sample import Sample

__all__ = [
    "SERIES_FORMATS",
    "check_series_output",
    "frames_folder",
    "require_extra",
    "stress_unit",
    "to_meshio",
    "write_series",
    "write_vtu",
]

#: The time-series formats `write_series` writes, by file suffix.
SERIES_FORMATS = (".vtkhdf", ".pvd")

#: VTK's cell types (vtkCellType.h): a grain of the plane, a grain of the block.
VTK_TRIANGLE = 5
VTK_TETRA = 10

#: Rows per chunk of the VTKHDF file's resizable datasets (a chunk of points is 1.5 MB).
_CHUNK = 1 << 16

#: The version of the VTKHDF specification the file follows: 2.0, which brought the time
#: steps of an UnstructuredGrid, the newest part of the format it uses (the oldest readers
#: that can read it accept it).
_VTKHDF_VERSION = (2, 0)

#: The frames of a ``.pvd``: ``increment_000042.vtu`` is the sample after increment 42.
_FRAME = "increment_{:06d}.vtu"


def require_extra(module: str) -> Any:
    """Import `module` (meshio or h5py), or say which extra brings it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"writing VTK files needs {module}: install the extra, pip install 'fractalcrush[vtk]'"
        ) from None


class _Grains(NamedTuple):
    """One frame: the grid's arrays, as every writer takes them."""

    points: np.ndarray  # (n · corners, 3) float64
    cells: np.ndarray  # (n, corners) int64, indices into points
    cell_type: int  # VTK_TRIANGLE or VTK_TETRA
    cell_data: dict[str, np.ndarray]  # one value per cell
    field_data: dict[str, np.ndarray]  # the sample's parameters and state
    time: float  # σ/σ0


def stress_unit(sample: Sample) -> float:
    """σ0 of the time axis (the figures' stress unit): σ0 of eq. (1), or with several
    materials the least σ0 among the initial triangles that are not voids."""
    s0 = sample.sigma0
    if isinstance(s0, np.ndarray):
        keep = np.ones(len(s0), dtype=bool)
        keep[list(sample.voids)] = False
        return float(s0[keep].min()) if keep.any() else float(s0.min())
    return float(s0)


#: Deepest element `_leaf_vertices` builds exactly: the plane's corners are integers in units
#: of ``h / 2^50`` to depth 100 (the engine's exact recursion: a corner at depth ``d`` is a
#: multiple of ``h / 2^⌈(d-1)/2⌉``), and the block's midpoints are exact float64 as deep.
_TOP_DOWN_DEPTH = 96
_UNITS = 2.0**50


def _leaf_vertices(sample: Sample, leaves: np.ndarray) -> np.ndarray:
    """`Sample.vertices` of `leaves`, bit for bit, built down the tree in one pass.

    `Sample.vertices` follows each grain's string up from the grain to the master (paper,
    "Orientation and position"): O(depth) per grain, twice what the compression cost per
    triangle. A frame needs every leaf, so here each level of the tree is made from the one
    above: a split of the plane puts the right angle of both children at the midpoint ``M`` of
    the hypotenuse, ``[M, x0, x1]`` for digit 0 and ``[M, x2, x0]`` for digit 1; a split of
    the block halves the edge ``x0–xt`` at ``z`` (``t`` the tag of the bisection rule, from
    the depth), ``[x0, …, z, …, x3]`` with ``z`` in place of ``xt`` and ``[x1, …, xt, z, …,
    x3]``. In the plane the corners are kept as integers in units of ``h / 2^50`` and scaled
    once at the end, as the engine's exact recursion does, so the result is the engine's to the
    last bit; deeper than `_TOP_DOWN_DEPTH` it asks the engine. O(elements) numpy work and
    the memory of two levels."""
    dim = sample.dimension
    master = sample.vertices(np.zeros(1, dtype=np.int64))[0]
    if dim == 2:
        h = sample.master_height
        if not np.array_equal(master, [[0.0, 0.0], [0.0, h], [h, 0.0]]):
            return sample.vertices(leaves)  # (not the master this construction starts from)
        master = np.array([[0.0, 0.0], [0.0, _UNITS], [_UNITS, 0.0]])
    c0, c1 = sample.children0, sample.children1
    rank = np.full(len(c0), -1, dtype=np.int64)
    rank[leaves] = np.arange(len(leaves))
    out = np.empty((len(leaves), dim + 1, dim))
    level, corners = np.zeros(1, dtype=np.int64), master[None]
    depth = 1  # of `level` (the master's string is "0")
    while len(level):
        r = rank[level]
        found = r >= 0
        out[r[found]] = corners[found]
        split = c0[level] != 0
        if split.any() and depth >= _TOP_DOWN_DEPTH:
            return sample.vertices(leaves)
        v = corners[split]
        depth += 1
        if dim == 2:
            m = (v[:, 1] + v[:, 2]) / 2
            first = np.stack([m, v[:, 0], v[:, 1]], axis=1)
            second = np.stack([m, v[:, 2], v[:, 0]], axis=1)
        else:
            t = (2, 1, 3)[depth % 3]  # the tag of the parent's split, by its child's depth
            z = (v[:, 0] + v[:, t]) / 2
            first = v.copy()
            first[:, t] = z
            second = np.concatenate([v[:, 1 : t + 1], z[:, None], v[:, t + 1 :]], axis=1)
        level = np.concatenate([c0[level][split], c1[level][split]]).astype(np.int64)
        corners = np.concatenate([first, second])
    if dim == 2:
        out *= sample.master_height / _UNITS  # (a power of two times h: exact scaling)
    return out


def _grains(sample: Sample) -> _Grains:
    """The grains in `sample` as cells with their data (one copy of each array)."""
    leaves = sample.leaves().astype(np.int64)
    # (n, 3, 2) in the plane, (n, 4, 3) in the block
    vertices = _leaf_vertices(sample, leaves)
    n, corners, dims = vertices.shape
    if dims == 2:
        xy = vertices
        # Anticlockwise (VTK's positive orientation: the normal along +z) where a triangle's
        # corners come clockwise.
        ax, ay = (xy[:, 1] - xy[:, 0]).T
        bx, by = (xy[:, 2] - xy[:, 0]).T
        vertices = np.zeros((n, 3, 3))
        vertices[:, :, :2] = xy
        cell_type = VTK_TRIANGLE
        flip = ax * by - ay * bx < 0
    else:
        # Positive volume, as VTK's tetrahedron expects (its first three corners anticlockwise
        # seen from the fourth).
        e = vertices[:, 1:] - vertices[:, :1]
        flip = np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2]) < 0
        cell_type = VTK_TETRA
    vertices[flip, 1:3] = vertices[flip, 2:0:-1]
    points = vertices.reshape(-1, 3)
    cells = np.arange(n * corners, dtype=np.int64).reshape(n, corners)
    ends = sample.increment_elements()
    cell_data = {
        "size_order": sample.size_orders[leaves],
        "coordination": sample.coordination[leaves],
        "material": sample.material[leaves],
        # increment k appended elements ends[k-1] .. ends[k] - 1 (0: those before the first)
        "increment": np.searchsorted(ends, leaves, side="right").astype(np.int32),
    }
    stress = sample.stress or 0.0
    time = stress / stress_unit(sample)
    field_data = {
        "stress": np.array([stress]),
        "TimeValue": np.array([time]),
        "increment": np.array([sample.n_increments], dtype=np.int64),
        "grid": np.array(sample.grid, dtype=np.int64),
        "materials": np.array([tuple(m) for m in sample.materials], dtype=np.float64),
        "seed": np.array([sample.seed], dtype=np.uint64),
        "initial_survival": np.array([sample.initial_survival]),
        "factor": np.array([sample.factor]),
        "tolerance": np.array([sample.tolerance]),
    }
    return _Grains(points, cells, cell_type, cell_data, field_data, time)


def to_meshio(sample: Sample) -> meshio.Mesh:
    """The grains in `sample` as a `meshio.Mesh`: one ``triangle`` or ``tetra`` cell per
    grain, with the cell and field data of this module's description, in the units of the
    figures. A new mesh holding copies of the arrays (109 bytes per triangle, 141 per
    tetrahedron). meshio 5.3 writes the field data into some formats and not others (not
    into a ``.vtu``: `write_vtu` adds it)."""
    return _mesh(require_extra("meshio"), _grains(sample))


def _mesh(meshio, g: _Grains) -> meshio.Mesh:
    kind = "triangle" if g.cell_type == VTK_TRIANGLE else "tetra"
    return meshio.Mesh(
        g.points,
        [(kind, g.cells)],
        cell_data={k: [v] for k, v in g.cell_data.items()},
        field_data=g.field_data,
    )


def _check_suffix(path: Path, allowed: Sequence[str], what: str) -> None:
    if path.suffix.lower() not in allowed:
        raise ValueError(f"{what} must end in {' or '.join(allowed)}, got {str(path)!r}")
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder: give the name of a file to write")


def write_vtu(sample: Sample, path: str | os.PathLike) -> None:
    """Write the grains in `sample` to `path`, a binary ``.vtu`` (VTK's XML unstructured
    grid, uncompressed: compressing would cost more than the compression of the sample), by
    meshio, through a temporary file renamed at the end."""
    path = Path(path)
    _check_suffix(path, (".vtu",), "path")
    _write_vtu_file(require_extra("meshio"), to_meshio(sample), path)


def _write_vtu_file(meshio, mesh, path: Path) -> None:
    """`mesh` as a binary, uncompressed ``.vtu`` at `path`, its field data included, through
    temporary files renamed at the end."""
    grid, tmp = tmp_name(path), tmp_name(path)
    try:
        # (meshio's name for the format: the temporary name does not end in .vtu)
        meshio.write(grid, mesh, file_format="vtu", compression=None)
        _add_field_data(grid, tmp, mesh.field_data)
        os.replace(tmp, path)
    finally:
        for name in (grid, tmp):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(name)


#: VTK's XML names of the field data's types.
_VTK_TYPES = {"f8": "Float64", "i8": "Int64", "u8": "UInt64"}


def _add_field_data(src: Path, dst: Path, field_data: dict[str, np.ndarray]) -> None:
    """Copy the ``.vtu`` `src` to `dst` with a ``<FieldData>`` element of `field_data` (as
    VTK's own writer places it, the first child of ``<UnstructuredGrid>``): meshio 5.3 reads
    a .vtu's field data but does not write it. The arrays are a few numbers, in ASCII (17
    significant digits: the float64 itself); the grid's arrays are copied as meshio wrote
    them, in blocks."""
    arrays = []
    for name, data in field_data.items():
        data = np.asarray(data)
        kind = _VTK_TYPES[f"{data.dtype.kind}{data.dtype.itemsize}"]
        parts = data.shape[1] if data.ndim == 2 else 1
        text = " ".join(
            repr(float(v)) if data.dtype.kind == "f" else str(int(v)) for v in data.reshape(-1)
        )
        arrays.append(
            f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{parts}" '
            f'NumberOfTuples="{data.shape[0]}" format="ascii">{text}</DataArray>\n'
        )
    block = ("<FieldData>\n" + "".join(arrays) + "</FieldData>\n").encode()
    tag = b"<UnstructuredGrid>"
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        head = fin.read(1 << 12)
        at = head.find(tag)
        if at < 0:
            raise RuntimeError(f"meshio wrote no <UnstructuredGrid> element in {src}")
        at += len(tag)
        fout.write(head[:at] + b"\n" + block + head[at:].lstrip(b"\n"))
        shutil.copyfileobj(fin, fout, 1 << 22)


def frames_folder(path: Path) -> Path:
    """The folder of a ``.pvd``'s frames: ``crush/`` beside ``crush.pvd``."""
    return path.with_suffix("")


def check_series_output(path: str | os.PathLike) -> Path:
    """`path` as `write_series` takes it, checked without writing anything: a name ending in
    ``.vtkhdf`` or ``.pvd`` that is not a folder, in a folder that exists; for a ``.pvd``, the
    folder of its frames absent or holding nothing but an earlier export's frames (which the
    export replaces)."""
    path = Path(path)
    _check_suffix(path, SERIES_FORMATS, "the output")
    if not path.parent.is_dir():
        raise ValueError(f"the output's folder {path.parent} does not exist")
    if path.suffix.lower() == ".pvd":
        frames = frames_folder(path)
        if frames.exists():
            if not frames.is_dir():
                raise ValueError(f"{frames}, the folder of the frames of {path}, is a file")
            other = [p.name for p in frames.iterdir() if not _is_frame(p.name)]
            if other:
                raise ValueError(
                    f"{frames}, the folder of the frames of {path}, holds other files "
                    f"({', '.join(sorted(other)[:3])}): give another output"
                )
    return path


def _is_frame(name: str) -> bool:
    stem = name.removeprefix("increment_").removesuffix(".vtu")
    return name.startswith("increment_") and name.endswith(".vtu") and stem.isdigit()


def write_series(
    sample: Sample, path: str | os.PathLike, increments: Iterable[int], *, progress: bool = False
) -> int:
    """Write `sample` after each of `increments` as a time series, time = σ/σ0 (the figures'
    axis), for ParaView's time slider. Returns the number of frames written.

    Parameters
    ----------
    sample : Sample
        A compressed sample (or one loaded from a run's checkpoint); read, never changed.
    path : path
        ``….vtkhdf``: one HDF5 file in VTK's VTKHDF format, an ``UnstructuredGrid`` with one
        time step per frame. ``….pvd``: a ParaView collection, its frames ``.vtu`` files in the
        folder beside it named as it without the suffix (``crush/`` for ``crush.pvd``),
        ``increment_000042.vtu`` for the sample after increment 42; a folder of an earlier
        export is replaced whole.
    increments : iterable of int
        Ascending, in ``[0, n_increments]``: the states after them (`Sample.at_increment`;
        0 is the initial grid, at time 0). `fractalcrush.plot.frame_increments` spaces
        frames evenly in log stress, as the movie does.
    progress : bool
        A progress bar (tqdm), one step per frame.

    The frames are made by `Sample.replay` (the sample advanced from frame to frame) and
    written one by one: memory holds one frame. Everything is written under temporary names
    and renamed once complete, so a failure leaves no partial file under the final names.

    Raises
    ------
    ValueError
        A name of another format, a folder, a missing folder, increments out of order or out
        of range (before anything is written).
    ImportError
        meshio or h5py missing (the ``fractalcrush[vtk]`` extra).
    """
    path = check_series_output(path)
    incs = check_increments(increments, sample.n_increments)
    writer = _VtkHdf(path) if path.suffix.lower() == ".vtkhdf" else _Pvd(path)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(incs), unit="frame", desc="exporting")
    try:
        for k, frame in zip(incs, sample.replay(incs), strict=True):
            writer.add(int(k), _grains(frame))
            if bar is not None:
                bar.update(1)
        writer.finish()
    except BaseException:
        writer.abort()
        raise
    finally:
        if bar is not None:
            bar.close()
    return len(incs)


class _VtkHdf:
    """A VTKHDF ``UnstructuredGrid`` with time steps, under a temporary name until `finish`.
    The layout is the one VTK's own writer (vtkHDFWriter) makes: every step's points, cells
    and data follow the last step's in flat datasets, and ``Steps`` says where each step
    starts. The grains' arrays are appended step by step to resizable datasets (a stream:
    one frame in memory); the few numbers of each step (its sizes and offsets, its field
    data) are kept and written at the end, since a write into HDF5 costs about a millisecond
    whatever its size."""

    def __init__(self, path: Path) -> None:
        h5py = require_extra("h5py")
        self.path, self.tmp = path, tmp_name(path)
        self.file = h5py.File(self.tmp, "w")
        root = self.file.create_group("VTKHDF")
        root.attrs["Version"] = np.array(_VTKHDF_VERSION, dtype=np.int64)
        # a fixed-length ASCII string, as VTK's reader expects it
        root.attrs["Type"] = np.bytes_(b"UnstructuredGrid")
        self.root = root
        for name in ("CellData", "FieldData", "PointData"):
            root.create_group(name)
        steps = root.create_group("Steps")
        for name in ("CellDataOffsets", "FieldDataOffsets", "FieldDataSizes", "PointDataOffsets"):
            steps.create_group(name)
        #: per step, by dataset path under /VTKHDF: one row each
        self.rows: dict[str, list] = {}
        self.totals = {"points": 0, "cells": 0, "ids": 0}

    def _keep(self, name: str, value) -> None:
        self.rows.setdefault(name, []).append(value)

    def _append(self, name: str, data: np.ndarray) -> None:
        """Append `data` along the first axis of the dataset `name`, made at its first use."""
        root = self.root
        if name not in root:
            root.create_dataset(
                name,
                shape=(0, *data.shape[1:]),
                maxshape=(None, *data.shape[1:]),
                dtype=data.dtype,
                chunks=(_CHUNK, *data.shape[1:]),
            )
        d = root[name]
        start = d.shape[0]
        d.resize(start + data.shape[0], axis=0)
        if data.shape[0]:
            d[start:] = data

    def add(self, k: int, g: _Grains) -> None:  # noqa: ARG002
        n, corners = g.cells.shape
        totals = self.totals
        # where this step starts in the flat datasets (one part per step)
        self._keep("Steps/Values", g.time)
        self._keep("Steps/PartOffsets", len(self.rows["Steps/Values"]) - 1)
        self._keep("Steps/NumberOfParts", 1)
        self._keep("Steps/PointOffsets", totals["points"])
        self._keep("Steps/CellOffsets", totals["cells"])
        self._keep("Steps/ConnectivityIdOffsets", totals["ids"])
        for name in g.cell_data:
            self._keep(f"Steps/CellDataOffsets/{name}", totals["cells"])
        for name, data in g.field_data.items():
            rows = self.rows.setdefault(f"FieldData/{name}", [])
            self._keep(f"Steps/FieldDataOffsets/{name}", sum(len(r) for r in rows))
            rows.append(data)
            # (components, tuples) of this step's array
            parts = data.shape[1] if data.ndim == 2 else 1
            self._keep(f"Steps/FieldDataSizes/{name}", (parts, data.shape[0]))
        self._keep("NumberOfPoints", len(g.points))
        self._keep("NumberOfCells", n)
        self._keep("NumberOfConnectivityIds", g.cells.size)
        self._append("Points", g.points)
        # Connectivity counts from the step's own points, Offsets from its own cells: n + 1
        # offsets per step, as VTK's writer makes them.
        self._append("Connectivity", g.cells.reshape(-1))
        self._append("Offsets", np.arange(0, (n + 1) * corners, corners, dtype=np.int64))
        self._append("Types", np.full(n, g.cell_type, dtype=np.uint8))
        for name, data in g.cell_data.items():
            self._append(f"CellData/{name}", data)
        totals["points"] += len(g.points)
        totals["cells"] += n
        totals["ids"] += g.cells.size

    def finish(self) -> None:
        for name, rows in self.rows.items():
            if name.startswith("FieldData/"):
                data = np.concatenate(rows)
            elif name == "Steps/Values":
                data = np.array(rows, dtype=np.float64)
            else:
                data = np.array(rows, dtype=np.int64)
            self.root.create_dataset(name, data=data)
        self.root["Steps"].attrs["NSteps"] = np.int64(len(self.rows.get("Steps/Values", ())))
        self.file.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.file.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.tmp)


class _Pvd:
    """A ParaView collection: each frame a ``.vtu`` (by meshio) in a temporary folder, then
    the folder put in place of an earlier export's and the ``.pvd`` renamed over its own."""

    def __init__(self, path: Path) -> None:
        self.meshio = require_extra("meshio")
        self.path = path
        self.folder = frames_folder(path)
        self.tmp = tmp_name(self.folder)
        self.tmp.mkdir()
        self.frames: list[tuple[float, str]] = []

    def add(self, k: int, g: _Grains) -> None:
        name = _FRAME.format(k)
        _write_vtu_file(self.meshio, _mesh(self.meshio, g), self.tmp / name)
        self.frames.append((g.time, name))

    def finish(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1")
        collection = ET.SubElement(root, "Collection")
        for time, name in self.frames:
            ET.SubElement(
                collection,
                "DataSet",
                timestep=repr(time),
                part="0",
                file=f"{self.folder.name}/{name}",
            )
        ET.indent(root)
        pvd_tmp = tmp_name(self.path)
        try:
            ET.ElementTree(root).write(pvd_tmp, encoding="utf-8", xml_declaration=True)
            old = None
            if self.folder.exists():  # an earlier export's frames (checked before writing)
                old = tmp_name(self.folder)
                os.replace(self.folder, old)
            os.replace(self.tmp, self.folder)
            os.replace(pvd_tmp, self.path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(pvd_tmp)

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

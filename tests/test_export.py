"""VTK files of a sample and of a run (fractalcrush.export, ``fractalcrush export``), read back
by VTK's own readers, the ones ParaView uses: vtkXMLUnstructuredGridReader for .vtu (and the
frames of a .pvd), vtkHDFReader for .vtkhdf."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import vtk
from vtk.util.numpy_support import vtk_to_numpy

import fractalcrush as fc
from fractalcrush import cli, export
from fractalcrush.plot import frame_increments

#: The box the grains tile: the plane's grid has unit area, the block is 3 x 3 x 3 cubes.
BOX = {2: 1.0, 3: 27.0}
CELL = {2: export.VTK_TRIANGLE, 3: export.VTK_TETRA}


@pytest.fixture(scope="module", params=[(5, 5), (3, 3, 3)], ids=["grid5x5", "block3x3x3"])
def sample(request):
    s = fc.Sample(request.param, seed=7)
    s.compress(until_triangles=3000 if len(request.param) == 2 else 1500)
    assert s.n_increments > 5
    return s


def read_vtu(path):
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    assert r.GetErrorCode() == 0
    return r.GetOutput()


def hdf_steps(path):
    """(times, [grid of each step]) of a .vtkhdf, read by vtkHDFReader."""
    r = vtk.vtkHDFReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    info = r.GetOutputInformation(0)
    times = np.array(info.Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS()))
    grids = []
    for step in range(r.GetNumberOfSteps()):
        r.SetStep(step)
        r.Update()
        g = vtk.vtkUnstructuredGrid()
        g.DeepCopy(r.GetOutput())
        grids.append(g)
    return times, grids


def cell_array(grid, name):
    a = grid.GetCellData().GetArray(name)
    assert a is not None, name
    return vtk_to_numpy(a)


def field(grid, name):
    a = grid.GetFieldData().GetArray(name)
    assert a is not None, name
    return vtk_to_numpy(a)


def sizes(grid, dimension):
    f = vtk.vtkCellSizeFilter()
    f.SetInputData(grid)
    f.Update()
    return cell_array(f.GetOutput(), "Area" if dimension == 2 else "Volume")


def assert_is_sample(grid, s):
    """`grid` holds the grains of `s`: one cell of the right type per grain in the sample, in
    the order of `leaves`, tiling the box, with the engine's size orders and co-ordination."""
    leaves = s.leaves()
    n, dim = s.n_in_sample, s.dimension
    assert grid.GetNumberOfCells() == n
    types = np.array([grid.GetCellType(c) for c in range(n)])
    assert np.all(types == CELL[dim])
    size = sizes(grid, dim)
    assert size.min() > 0  # every cell positively oriented
    np.testing.assert_allclose(size.sum(), BOX[dim], rtol=1e-12)
    # each grain's own size, from its size order: 2^-r of an initial element
    initial = BOX[dim] / (2 * np.prod(s.grid) if dim == 2 else 6 * np.prod(s.grid))
    np.testing.assert_allclose(size, initial * 2.0 ** -s.size_orders[leaves], rtol=1e-9)
    np.testing.assert_array_equal(cell_array(grid, "size_order"), s.size_orders[leaves])
    np.testing.assert_array_equal(cell_array(grid, "coordination"), s.coordination[leaves])
    np.testing.assert_array_equal(cell_array(grid, "material"), s.material[leaves])
    # the cells are the engine's grains, corner for corner (as a set: the writer may turn a
    # grain's corners round to orient it)
    pts = vtk_to_numpy(grid.GetPoints().GetData()).reshape(n, dim + 1, 3)[:, :, :dim]
    np.testing.assert_array_equal(np.sort(pts, axis=1), np.sort(s.vertices(leaves), axis=1))


def test_a_vtu_holds_one_cell_per_grain_tiling_the_box(sample, tmp_path):
    path = tmp_path / "crush.vtu"
    sample.to_vtk(path)
    grid = read_vtu(path)
    assert_is_sample(grid, sample)
    assert field(grid, "stress")[0] == sample.stress
    unit = sample.sigma0
    assert field(grid, "TimeValue")[0] == pytest.approx(sample.stress / unit, rel=1e-15)
    assert field(grid, "increment")[0] == sample.n_increments
    np.testing.assert_array_equal(field(grid, "grid"), sample.grid)
    assert field(grid, "seed")[0] == sample.seed
    np.testing.assert_array_equal(field(grid, "materials"), [tuple(sample.materials[0])])
    assert [p.name for p in tmp_path.iterdir()] == ["crush.vtu"]  # no temporary file left


def test_the_increment_of_each_grain_is_when_it_was_made(sample, tmp_path):
    path = tmp_path / "crush.vtu"
    sample.to_vtk(path)
    made = cell_array(read_vtu(path), "increment")
    leaves = sample.leaves()
    assert made.min() >= 0 and made.max() == sample.n_increments
    for k in (0, 1, sample.n_increments // 2, sample.n_increments - 1):
        # a grain made by increment k at the latest was in the sample after increment k
        then = set(sample.at_increment(k).leaves().tolist())
        np.testing.assert_array_equal(made <= k, [int(i) in then for i in leaves], err_msg=k)


@pytest.mark.parametrize("grid", [(5, 5), (1, 1), (7, 3), (3, 3, 3), (2, 3, 4), (1, 1, 1)])
def test_the_corners_built_down_the_tree_are_the_engines_to_the_last_bit(grid):
    s = fc.Sample(grid, seed=11)
    s.compress(until_triangles=4000)
    leaves = s.leaves().astype(np.int64)
    np.testing.assert_array_equal(export._leaf_vertices(s, leaves), s.vertices(leaves))


def test_to_meshio_is_the_same_grid(sample):
    mesh = sample.to_meshio()
    (block,) = mesh.cells
    assert block.type == ("triangle" if sample.dimension == 2 else "tetra")
    assert len(block.data) == sample.n_in_sample
    leaves = sample.leaves()
    np.testing.assert_array_equal(mesh.cell_data["size_order"][0], sample.size_orders[leaves])
    np.testing.assert_array_equal(mesh.cell_data["coordination"][0], sample.coordination[leaves])
    assert mesh.field_data["stress"][0] == sample.stress


def test_voids_are_not_cells(tmp_path):
    s = fc.Sample((5, 5), seed=3, voids=[0, 7, 20])
    s.compress(until_triangles=800)
    s.to_vtk(tmp_path / "v.vtu")
    grid = read_vtu(tmp_path / "v.vtu")
    assert grid.GetNumberOfCells() == s.n_in_sample
    np.testing.assert_allclose(sizes(grid, 2).sum(), 1.0 - s.void_area, rtol=1e-12)


def test_to_vtk_refuses_another_suffix_and_a_folder(tmp_path, sample):
    with pytest.raises(ValueError, match=r"path must end in \.vtu"):
        sample.to_vtk(tmp_path / "crush.vtk")
    (tmp_path / "d.vtu").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        sample.to_vtk(tmp_path / "d.vtu")


@pytest.mark.parametrize("suffix", [".vtkhdf", ".pvd"])
def test_a_series_has_its_frames_in_increasing_stress(sample, tmp_path, suffix):
    incs = frame_increments(sample.history, 5)
    path = tmp_path / f"crush{suffix}"
    assert export.write_series(sample, path, incs) == 5
    times, grids = series(path)
    unit = export.stress_unit(sample)
    # (the first frame is the grid before any crushing, at stress 0, as the movie's)
    stress = np.concatenate([[0.0], sample.history.stress])[incs]
    assert incs[0] == 0
    np.testing.assert_allclose(times, stress / unit, rtol=1e-15)
    assert np.all(np.diff(times) > 0)
    for k, grid, s in zip(incs, grids, stress, strict=True):
        assert field(grid, "increment")[0] == k
        assert field(grid, "stress")[0] == s
        np.testing.assert_array_equal(field(grid, "grid"), sample.grid)
        np.testing.assert_array_equal(field(grid, "materials"), [tuple(sample.materials[0])])
        assert grid.GetNumberOfCells() == sample.at_increment(int(k)).n_in_sample
        np.testing.assert_allclose(sizes(grid, sample.dimension).sum(), BOX[sample.dimension])
    assert_is_sample(grids[-1], sample)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def series(path):
    """(times, grids) of a .vtkhdf or a .pvd."""
    if path.suffix == ".vtkhdf":
        return hdf_steps(path)
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    items = root.find("Collection").findall("DataSet")
    times = np.array([float(d.get("timestep")) for d in items])
    grids = [read_vtu(path.parent / d.get("file")) for d in items]
    for t, g in zip(times, grids, strict=True):
        assert field(g, "TimeValue")[0] == t
    return times, grids


@pytest.mark.parametrize("suffix", [".vtkhdf", ".pvd"])
def test_a_failed_series_leaves_the_earlier_file_whole(sample, tmp_path, monkeypatch, suffix):
    path = tmp_path / f"crush{suffix}"
    export.write_series(sample, path, [1, 2])
    before = sorted(p.name for p in tmp_path.rglob("*"))
    calls = []
    real = export._grains

    def failing(frame):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real(frame)

    monkeypatch.setattr(export, "_grains", failing)
    with pytest.raises(OSError, match="No space"):
        export.write_series(sample, path, [1, 3, 5, 7])
    monkeypatch.setattr(export, "_grains", real)
    assert len(calls) == 3
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing left over
    assert len(series(path)[0]) == 2


def test_a_pvd_export_replaces_an_earlier_one_whole(sample, tmp_path):
    path = tmp_path / "crush.pvd"
    export.write_series(sample, path, [1, 2, 3, 4])
    export.write_series(sample, path, [0, 5])
    assert sorted(p.name for p in (tmp_path / "crush").iterdir()) == [
        "increment_000000.vtu",
        "increment_000005.vtu",
    ]
    times, grids = series(path)
    assert times[0] == 0 and grids[0].GetNumberOfCells() == sample.at_increment(0).n_in_sample


def test_a_series_refuses_bad_increments_before_writing(sample, tmp_path):
    n = sample.n_increments
    for bad in ([], [2, 1], [1, 1], [-1], [n + 1], [1.5]):
        with pytest.raises(ValueError, match=rf"ascending integers in \[0, {n}\]"):
            export.write_series(sample, tmp_path / "c.vtkhdf", bad)
    (tmp_path / "crush").mkdir()
    (tmp_path / "crush" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds other files"):
        export.write_series(sample, tmp_path / "crush.pvd", [1])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["crush", "notes.txt"]


# -- the command ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    args = ["--until-triangles", "3000", "--quiet", "--no-figures"]
    assert cli.main(["run", "--out", str(out), *args]) == 0
    return out


@pytest.mark.parametrize("suffix", [".vtkhdf", ".pvd"])
def test_export_of_a_run_folder_has_five_steps_the_last_the_final_sample(
    run_dir, tmp_path, suffix, capsys
):
    path = tmp_path / f"crush{suffix}"
    assert cli.main(["export", str(run_dir), "--out", str(path), "--frames", "5"]) == 0
    assert f"wrote {path} (5 frames" in capsys.readouterr().out
    final = fc.Sample.load(run_dir / "checkpoint.fcs")
    times, grids = series(path)
    assert len(times) == 5 and np.all(np.diff(times) > 0)
    assert times[-1] == final.stress / final.sigma0
    assert_is_sample(grids[-1], final)
    incs = [int(field(g, "increment")[0]) for g in grids]
    np.testing.assert_array_equal(incs, frame_increments(final.history, 5))


def test_export_of_chosen_increments(run_dir, tmp_path):
    path = tmp_path / "some.vtkhdf"
    rc = cli.main(["export", str(run_dir), "--out", str(path), "--increments", "0", "4", "9"])
    assert rc == 0
    times, grids = hdf_steps(path)
    assert [int(field(g, "increment")[0]) for g in grids] == [0, 4, 9]
    assert times[0] == 0 and grids[0].GetNumberOfCells() == 50


def test_export_refuses_bad_input_in_one_line_before_writing(run_dir, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.vtkhdf").mkdir()
    n = fc.Sample.load(run_dir / "checkpoint.fcs").n_increments
    cases = [
        ([str(tmp_path / "none"), "--out", str(tmp_path / "c.vtkhdf")], "no such folder"),
        ([str(tmp_path / "afile"), "--out", str(tmp_path / "c.vtkhdf")], "is a file"),
        ([str(run_dir), "--out", str(tmp_path / "folder.vtkhdf")], "is a folder"),
        ([str(run_dir), "--out", str(tmp_path / "c.vtk")], "must end in .vtkhdf or .pvd"),
        ([str(run_dir), "--out", str(tmp_path / "no" / "c.pvd")], "does not exist"),
        ([str(run_dir), "--out", str(tmp_path / "c.pvd"), "--frames", "0"], "must be an integer"),
        ([str(run_dir), "--out", str(tmp_path / "c.pvd"), "--frames", "x"], "expected an integer"),
        ([str(run_dir), "--out", str(tmp_path / "c.pvd"), "--increments", "3", "2"], "ascending"),
        ([str(run_dir), "--out", str(tmp_path / "c.pvd"), "--increments", str(n + 1)], f"{n}]"),
        ([str(run_dir), "--out", str(tmp_path / "c.pvd"), "--increments", "-1"], ">= 0"),
        (
            [str(run_dir), "--out", str(tmp_path / "c.pvd"), "--frames", "3", "--increments", "1"],
            "not allowed with argument",
        ),
    ]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for args, said in cases:
        try:
            rc = cli.main(["export", *args])
        except SystemExit as e:  # (argparse's refusals)
            rc = e.code
        assert rc == cli.EXIT_USAGE, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and said in lines[0], (args, lines)
        assert sorted(p.name for p in tmp_path.rglob("*")) == before, args


def test_the_export_bench_runs_and_prints_each_ratio():
    bench = os.path.join(os.path.dirname(__file__), "..", "benches", "export.py")
    r = subprocess.run(
        [sys.executable, bench, "--triangles", "5000", "--repeats", "1", "--series-frames", "1,3"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    ratios = [line for line in r.stdout.splitlines() if "x the compression (target" in line]
    assert len(ratios) == 4  # .vtu and .vtkhdf, for each sampler
    memory = [line for line in r.stdout.splitlines() if "frames: peak" in line]
    assert len(memory) == 4  # 1 and 3 frames, for each format

"""docs/outputs.md names every column of history.csv and every key of history.npz and
run.json, and names nothing a run does not write."""

import json
import os
import re

import numpy as np
import pytest
from test_cli import made_run, run

DOC = os.path.join(os.path.dirname(__file__), "..", "docs", "outputs.md")


def documented(section: str) -> list[str]:
    """The names in the first column of the table under ``## `section` `` (a file's name) or
    ``## section`` (a heading in words)."""
    with open(DOC, encoding="utf-8") as fh:
        text = fh.read()
    heading = f"## {section}\n" if " " in section else f"## `{section}`\n"
    body = text.split(heading, 1)[1].split("\n## ", 1)[0]
    names = []
    for line in body.splitlines():
        m = re.match(r"\| ([^|]*`[^|]*) \|", line)
        if m:
            names += re.findall(r"`([^`]+)`", m.group(1))
    return names


def flat_keys(d: dict, prefix: str = "") -> set[str]:
    keys = set()
    for k, v in d.items():
        keys.add(prefix + k)
        if isinstance(v, dict):
            keys |= flat_keys(v, prefix + k + ".")
    return keys


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    # K = 0.01 takes eq. (10) below 0 early, so that every key of run.json is filled
    return made_run(tmp_path_factory, "outputs", "--k", "0.01")


def test_every_run_json_key_is_documented_and_no_other(folder):
    meta = json.loads((folder / "run.json").read_text())
    assert meta["final"]["void_ratio_below_zero"] is not None
    assert set(documented("run.json")) == flat_keys(meta)


def test_every_history_column_is_documented(folder):
    header = (folder / "history.csv").read_text().splitlines()[0].split(",")
    names = documented("history.csv")
    plain = [c for c in header if not c.startswith("splits_r")]
    assert set(plain) | {"splits_r0", "splits_r1"} == set(names)
    assert header[: len(plain)] == plain and header[len(plain)] == "splits_r0"


def test_every_npz_key_is_documented(folder):
    assert set(np.load(folder / "history.npz").files) == set(documented("history.npz"))


def test_every_file_is_documented(folder):
    names = set(documented("The files"))
    assert set(os.listdir(folder)) <= names and ".fractalcrush.lock" in names


# -- reloading the outputs ------------------------------------------------------------------
def assert_same_history(a, b):
    """Every field of two histories equal, arrays with the same dtype and shape."""
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert type(x) is type(y) and x == y, f.name


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"strength": "quenched"},
        {"strength": "quenched", "stepping": "increments"},
        {"boundary": "periodic", "sampler": "classes"},
        {"voids": [0, 7, 19]},
        {"grid": (2, 1), "m": [5.0, 5.0, 9.0, 9.0], "a": [4.0, 4.0, 1.5, 1.5]},
    ],
    ids=["paper", "quenched", "quenched-increments", "periodic-classes", "voids", "melange"],
)
def test_history_save_load_round_trips_exactly(tmp_path, kw):
    from fractalcrush import History, Sample

    s = Sample(seed=4, **kw)
    h = s.compress(until_triangles=1500)
    path = tmp_path / "h.npz"
    h.save(path)
    back = History.load(path)
    assert_same_history(h, back)
    # and again: the width of `splits` does not grow by a round (it is padded on build)
    back.save(tmp_path / "again.npz")
    assert_same_history(h, History.load(tmp_path / "again.npz"))
    # what is derived from it is the same too
    np.testing.assert_array_equal(back.counts(), h.counts())
    assert back.fractal_dimension() == h.fractal_dimension()
    np.testing.assert_array_equal(back._void_ratio(1e-4, 0.7), h._void_ratio(1e-4, 0.7))
    assert repr(back) == repr(h)


def test_history_save_takes_the_name_as_given_and_a_file(tmp_path):
    from fractalcrush import History, Sample

    h = Sample(seed=1).compress(until_triangles=600)
    h.save(tmp_path / "record")  # np.savez would have written record.npz
    assert (tmp_path / "record").is_file() and not (tmp_path / "record.npz").exists()
    with open(tmp_path / "fh.npz", "wb") as fh:
        h.save(fh)
    with open(tmp_path / "fh.npz", "rb") as fh:
        assert_same_history(h, History.load(fh))


def test_history_of_no_increment_round_trips(tmp_path):
    from fractalcrush import History, Sample

    s = Sample(seed=0)
    h = s.history
    assert len(h) == 0
    h.save(tmp_path / "h.npz")
    assert_same_history(h, History.load(tmp_path / "h.npz"))


def test_a_run_folders_history_npz_loads_as_the_checkpoints_history(folder):
    from fractalcrush import History, Sample

    loaded = History.load(folder / "history.npz")
    assert_same_history(Sample.load(folder / "checkpoint.fcs").history, loaded)
    npz = np.load(folder / "history.npz")
    assert float(npz["k"]) == 0.01  # the run's K, for the derived keys


def test_history_load_refuses_what_is_not_a_history(tmp_path):
    from fractalcrush import History

    np.savez(tmp_path / "other.npz", x=np.arange(3))
    with pytest.raises(ValueError, match="lacks stress, n_triangles"):
        History.load(tmp_path / "other.npz")
    (tmp_path / "text.npz").write_text("not an archive")
    with pytest.raises(ValueError, match="not a NumPy archive"):
        History.load(tmp_path / "text.npz")
    with pytest.raises(FileNotFoundError):
        History.load(tmp_path / "missing.npz")


def test_history_load_reads_a_file_without_the_new_keys(tmp_path):
    """A history.npz of an earlier release (the record and the derived keys only)."""
    from fractalcrush import History, Sample

    h = Sample(seed=2).compress(until_triangles=800)
    old = {
        k: getattr(h, k) for k in ("stress", "n_triangles", "passes", "splits", "hit_max_passes")
    }
    np.savez_compressed(
        tmp_path / "old.npz", initial_counts=h.initial_counts, d0=h.d0, k=5e-4, e0=0.7, **old
    )
    back = History.load(tmp_path / "old.npz")
    np.testing.assert_array_equal(back.splits, h.splits)
    assert back.d0 == h.d0 and back.parameters == {} and back.stopped_by == ""


# -- the small ones ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw,says",
    [
        ({}, None),
        ({"strength": "quenched"}, "quenched strengths (continuous stepping)"),
        ({"strength": "quenched", "stepping": "increments"}, "(increments stepping)"),
        ({"boundary": "periodic"}, "periodic boundary"),
        ({"sampler": "classes"}, "classes sampler"),
        ({"voids": [0, 7, 19]}, "3 voids"),
        ({"voids": [4]}, "1 void,"),
        (
            {"grid": (1, 1), "m": [5.0, 9.0], "a": [4.0, 1.0]},
            "2 materials (m=5, a=4, sigma0=1; m=9, a=1, sigma0=1)",
        ),
    ],
)
def test_repr_says_what_sets_a_sample_apart(kw, says):
    from fractalcrush import Sample

    text = repr(Sample(seed=0, **kw))
    paper = repr(Sample(seed=0))
    if says is None:
        assert (
            text
            == paper
            == (
                "<fractalcrush.Sample 5x5 grid, 50 triangles in the sample (155 elements), "
                "m=5, a=4, seed=0>"
            )
        )
    else:
        assert says in text and text != paper


def test_repr_of_many_materials_stays_short():
    from fractalcrush import Sample

    s = Sample(grid=(2, 2), m=[float(k + 2) for k in range(8)], seed=0)
    assert "8 materials (m=2, a=4, sigma0=1; m=3" in repr(s) and "and 5 more)" in repr(s)


def test_compress_increments_count_from_the_call_and_the_cli_from_the_run(tmp_path):
    """`Sample.compress(increments=N)` makes N more; `--increments N` goes to N in all."""
    from fractalcrush import Sample

    s = Sample(seed=0)
    s.compress(increments=30)
    s.compress(increments=30)
    assert s.n_increments == 60
    out = tmp_path / "run"
    args = ["--seed", "0", "--no-figures", "--quiet"]
    assert run("run", "--out", str(out), "--increments", "30", *args).returncode == 0
    r = run("resume", str(out), "--increments", "60", "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "run.json").read_text())["final"]["increments"] == 60
    np.testing.assert_array_equal(np.load(out / "history.npz")["stress"], s.history.stress)

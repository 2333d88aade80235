"""The study scripts run and their output parses (small scenes)."""

import json
import os
import subprocess
import sys

import pytest

import fractalcrush as fc
from fractalcrush import Sample

BENCHES = os.path.join(os.path.dirname(__file__), "..", "benches")


def test_accuracy_quick_runs_and_parses(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            os.path.join(BENCHES, "accuracy.py"),
            "--quick",
            "--out",
            str(tmp_path),
            "--until-triangles",
            "2500",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "accuracy.json").read_text())
    assert data["seeds"] == 2
    labels = [row["label"] for row in data["rows"]]
    assert any("tolerance 0," in lbl for lbl in labels)
    assert any("classes sampler" in lbl for lbl in labels)
    assert any("continuous" in lbl for lbl in labels)
    for row in data["rows"]:
        for key in ("seconds", "D_dev", "n_mean", "e_mean", "uc_mean", "n_sd"):
            assert row[key] == row[key] and row[key] >= 0  # finite, not NaN
    # the reference rows deviate from themselves by exactly nothing
    for row in data["rows"]:
        if row["group"] in ("finest", "events"):
            assert row["n_max"] == 0 and row["e_max"] == 0
    ext = data["extremes"]
    assert len(ext) == 2 * 5 * 5 and all(e["finite"] for e in ext)
    # a = 0 is no fractal in any seed (docs/model.md); a = 4 is one in every seed
    for e in ext:
        if e["a"] == 0:
            assert e["fractal_seeds"] == 0 and e["D"] != e["D"] and e["why_not"]["D > 2"] == 2
        if e["a"] == 4:
            assert e["fractal_seeds"] == 2 and 1 < e["D"] < 2
    md = (tmp_path / "accuracy.md").read_text()
    assert "| setting |" in md and "## The model at its extremes" in md
    assert "| paper | 0.5 | 0 |" in md and "| no fractal range | 0/2 |" in md
    assert (tmp_path / "accuracy.png").stat().st_size > 10_000
    # the extremes alone: that section is replaced, the rest of the page stays as it was
    head = md[: md.index("## The model at its extremes")]
    r = subprocess.run(
        [sys.executable, os.path.join(BENCHES, "accuracy.py"), "--extremes-only", "--quick"]
        + ["--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    md2 = (tmp_path / "accuracy.md").read_text()
    assert md2.startswith(head) and "Re-run alone by `python benches/accuracy.py" in md2
    assert md2.count("## The model at its extremes") == 1
    assert json.loads((tmp_path / "accuracy.json").read_text())["extremes"] == ext


def test_presets():
    s = Sample.from_preset("recommended", seed=3)
    assert (s.sampler, s.tolerance, s.factor) == ("classes", 0.02, 1.01)
    p = Sample.from_preset("paper-1997")
    assert p.parameters() == Sample().parameters()
    q = Sample.from_preset("quenched", factor=1.02)
    assert (q.strength, q.stepping, q.factor) == ("quenched", "continuous", 1.02)
    assert set(fc.PRESETS) == {"paper-1997", "recommended", "quenched"}
    with pytest.raises(ValueError, match="preset"):
        Sample.from_preset("fastest")


def test_scenes_quick_runs_and_writes_where_told(tmp_path):
    r = subprocess.run(
        [sys.executable, os.path.join(BENCHES, "scenes.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "scenes.md").read_text()
    for row in ("| walls |", "| periodic |", "| dense |", "| 10 % voids |", "| 1·10^5 |"):
        assert row in text
    assert (tmp_path / "scenes.png").stat().st_size > 10_000


def test_large_run_prints_its_tables(tmp_path):
    r = subprocess.run(
        [sys.executable, os.path.join(BENCHES, "large_run.py"), "--sizes", "5000"]
        + ["--samplers", "classes", "--keep", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    rows = [ln for ln in r.stdout.splitlines() if ln.startswith("| classes |")]
    assert len(rows) == 4  # printed as it came, then in each of the three tables
    cells = rows[1].strip("|").split("|")
    assert float(cells[2]) > 0 and float(cells[3]) >= float(cells[2])  # whole run ≥ compression
    kept = set(os.listdir(tmp_path / "classes-5e+03"))
    assert {"figure12.png", "figure13.png", "run.json"} <= kept


def test_three_d_quick_runs_and_parses(tmp_path):
    out = tmp_path / "three-d.json"
    args = "--seeds 2 --grid 2x2x2 --tetrahedra 1500 --sweep-tetrahedra 800 --settle-to 3000"
    script = os.path.join(BENCHES, "three_d.py")
    cmd = [sys.executable, script, *args.split(), "--settle-seeds", "1", "--json", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["seeds"] == 2 and data["paper_scene"]["grid"] == [2, 2, 2]
    assert len(data["paper_scene"]["D of sections"]) == 6  # three per seed
    assert len(data["sweep"]) == 11 and {row["a"] for row in data["sweep"]} >= {0.0, 4.0}
    assert [row["k"] for row in data["void_ratio"]] == [
        fc.history.DEFAULT_K,
        fc.history.DEFAULT_K / 10,
    ]
    assert "| D (3-D) |" in r.stdout and "### How large a sample must be" in r.stdout


def test_store_cores_prints_loads_on_every_core_and_on_one(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            os.path.join(BENCHES, "store.py"),
            "--cores",
            "--sizes",
            "3000",
            "--repeats",
            "1",
            "--samples",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    rows = [line.split("|")[1:-1] for line in r.stdout.splitlines() if line.startswith("| ")]
    made = [row for row in rows if row[0].strip() == "compression (one core)"]
    loads = [row for row in rows if row[1].strip() in ("every core", "1")]
    assert len(made) == 1 and [row[1].strip() for row in loads] == ["every core", "1"]
    n = int(made[0][1].replace(",", ""))
    assert n >= 3000 and all(int(row[0].replace(",", "")) == n for row in loads)
    assert all(float(row[3]) > 0 and float(row[6].replace(",", "")) > 0 for row in loads)
    assert (tmp_path / "classes-seed0-3000.fcs").is_file()  # kept for the next call

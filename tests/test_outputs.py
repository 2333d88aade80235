"""docs/outputs.md names every column of history.csv and every key of history.npz and
run.json, and names nothing a run does not write."""

import json
import os
import re

import numpy as np
import pytest
from test_cli import run

DOC = os.path.join(os.path.dirname(__file__), "..", "docs", "outputs.md")


def documented(section: str) -> list[str]:
    """The names in the first column of the table under ``## `section` ``."""
    with open(DOC, encoding="utf-8") as fh:
        text = fh.read()
    body = text.split(f"## `{section}`\n", 1)[1].split("\n## ", 1)[0]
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
    out = tmp_path_factory.mktemp("outputs") / "out"
    r = run("run", "--out", str(out), "--until-triangles", "3000", "--k", "0.01", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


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
    names = set(documented("the files"))
    assert set(os.listdir(folder)) <= names and ".fractalcrush.lock" in names

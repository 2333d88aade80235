"""Every example a user reads runs as written: the code blocks of README.md and of the docs
pages (docs/**/*.md), and the scripts of examples/.

- ```python blocks are saved as a script and run by a fresh interpreter (``python FILE``), as a
  user who copies one into a file would run it: a sweep without a main guard is exercised as
  such. The blocks of one page run in order in one temporary folder (a page that makes a run
  and then reloads it reads what its earlier block wrote), each in its own process.
- ```toml blocks are scene files: each is run by ``fractalcrush run --scene`` with a small
  ``--until-triangles`` (the command line wins over the scene), so that the scene is read,
  checked and run in full at a fraction of its size.
- ```console blocks (``$ `` marks a command) and ```sh blocks are run line by line with bash,
  ``python -m fractalcrush`` / ``fractalcrush`` by this interpreter, except:
  the set-up commands in `SETUP` (installing, making a venv, cloning, running this test suite:
  tests/run has done them before this test runs). A command shown but not run (one that needs
  a cluster, or a minute's work) stands in a ```shell-session block (the same highlighting as
  console, `SHOWN`), so that the page carries no note about this test.
- A ```text block that follows a python block with nothing but "prints" between them is that
  block's output: what the script prints must be exactly it.
- The MyST notebook pages (``{code-cell}`` blocks, the tutorial) are executed by the docs
  build (docs/build, called by tests/run), not here.

A block fails the test with the page, the line of the block and its stderr. The pages and
scripts run side by side, one per core.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = sorted(
    [ROOT / "README.md"]
    + [p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.relative_to(ROOT).parts]
)
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
RUNNABLE = {"python", "toml", "console", "sh", "bash", "shell"}

#: The language of a block of commands that is shown, not run (Pygments' other name for
#: console, so the reader sees it alike).
SHOWN = "shell-session"
#: Commands that set up the package or run this very suite: done by tests/run before this test.
SETUP = re.compile(
    r"^\s*(pip |python3? -m pip |python3? -m venv |source |\. |git |cd |bash tests/run"
    r"|bash \.ci/|cargo |maturin )"
)
#: A scene block is run to this many triangles instead of its own target.
SCENE_TRIANGLES = 3000
#: Per block (a block's own run takes seconds).
TIMEOUT_S = 120

FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```\s*$", re.S | re.M)


def blocks(page: Path) -> list[tuple[str, int, str, str]]:
    """(language, line of the opening fence, text, the text before it since the previous
    block) of every fenced block of `page`."""
    text = page.read_text()
    found, end = [], 0
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        found.append((m.group(1).strip(), line, m.group(2), text[end : m.start()]))
        end = m.end()
    return found


def _env() -> dict:
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"  # no display; figures are saved, not shown
    env.pop("PYTHONPATH", None)  # the installed package, not the source tree
    return env


def _run(cmd: list[str] | str, cwd: Path, where: str, shell: bool = False) -> str:
    done = subprocess.run(
        cmd,
        cwd=cwd,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        shell=shell,
        executable="/bin/bash" if shell else None,
        stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 0, (
        f"{where} failed (exit {done.returncode}):\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    )
    return done.stdout


def _commands(lang: str, text: str) -> list[str]:
    """The commands of a console (``$ ``-prefixed lines) or sh block that this test runs."""
    if lang == "console":
        lines = [ln[2:] for ln in text.splitlines() if ln.startswith("$ ")]
    else:
        lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    python = shlex.quote(sys.executable)
    return [
        re.sub(r"^(python3? -m fractalcrush|fractalcrush)\b", f"{python} -m fractalcrush", ln)
        for ln in lines
        if not SETUP.match(ln)
    ]


def run_page(page: Path, folder: Path) -> int:
    """Run every block of `page` in `folder`, in order; the number of blocks run."""
    ran, printed = 0, None
    for lang, line, text, before in blocks(page):
        where = f"{page.relative_to(ROOT)}:{line} ({lang} block)"
        if lang == "text" and printed is not None and before.strip() in ("", "prints"):
            assert printed.rstrip() == text.rstrip(), (
                f"{where}: the block before printed\n{printed}"
            )
        printed = None
        if lang == "python":
            script = folder / f"block_{line}.py"
            script.write_text(text)
            printed = _run([sys.executable, script.name], folder, where)
        elif lang == "toml":
            scene = folder / f"scene_{line}.toml"
            scene.write_text(text)
            out = f"scene-out-{line}"
            cmd = [sys.executable, "-m", "fractalcrush", "run", "--scene", scene.name]
            _run(cmd + ["--until-triangles", str(SCENE_TRIANGLES), "--out", out, "--quiet"],
                 folder, where)  # fmt: skip
            assert (folder / out / "run.json").exists(), f"{where} wrote no run.json"
        elif lang in RUNNABLE:
            commands = _commands(lang, text)
            for cmd in commands:
                _run(cmd, folder, f"{where}: {cmd}", shell=True)
            ran += bool(commands)
            continue
        else:
            continue
        ran += 1
    return ran


def test_pages_are_found():
    """The examples are where this test looks (a moved docs folder must not empty it)."""
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/getting-started.md", "docs/howto/reload.md"} <= names
    assert len(EXAMPLES) >= 3


CODE_PAGES = [p for p in PAGES if any(b[0] in RUNNABLE for b in blocks(p))]


def _run_script(script: Path, folder: Path) -> int:
    _run([sys.executable, str(script)], folder, f"examples/{script.name}")
    return 1


@pytest.fixture(scope="module")
def started(request, tmp_path_factory):
    """Every selected page and script, started at once on a pool of one thread per core (each
    drives its own subprocesses, which are independent), so that the whole takes about the
    time of its CPU work divided by the cores; each test below waits for its own."""
    selected = {
        item.callspec.params.get("page") or item.callspec.params.get("script")
        for item in request.session.items
        if item.module is request.module and hasattr(item, "callspec")
    }
    workers = max(1, min(os.cpu_count() or 1, 4))
    with ThreadPoolExecutor(workers) as pool:
        jobs = {}
        for p in CODE_PAGES:
            if p in selected:
                jobs[p] = pool.submit(run_page, p, tmp_path_factory.mktemp("page"))
        for s in EXAMPLES:
            if s in selected:
                jobs[s] = pool.submit(_run_script, s, tmp_path_factory.mktemp("example"))
        yield jobs
        for job in jobs.values():
            job.cancel()


@pytest.mark.parametrize("page", CODE_PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_page_blocks_run(page: Path, started):
    ran = started[page].result()
    assert ran >= 1, f"{page} has code blocks but none of them ran"


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_script_runs(script: Path, started):
    started[script].result()


def test_commands_are_chosen_as_documented():
    """The selection rules above, on a made-up block: set-up lines are left out, the
    package's commands run by this interpreter, and a shown block is not runnable."""
    assert SHOWN not in RUNNABLE
    text = (
        "$ pip install .\n"
        "$ python -m fractalcrush run --quiet\n"
        "output line\n"
        "$ fractalcrush plot out\n"
    )
    python = shlex.quote(sys.executable)
    assert _commands("console", text) == [
        f"{python} -m fractalcrush run --quiet",
        f"{python} -m fractalcrush plot out",
    ]

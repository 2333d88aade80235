"""Reload the outputs of `fractalcrush run` and redraw them without re-running: the record
from history.npz (a derived quantity recomputed for another K), the whole sample from
checkpoint.fcs (Figure 12), each figure in another format.

    python examples/replot.py [RUN_DIR]   # default: makes a short run into ./run first
"""

import subprocess
import sys
from pathlib import Path

from fractalcrush import History, Sample, plot

run = Path(sys.argv[1] if len(sys.argv) > 1 else "run")
if not (run / "history.npz").exists():
    cmd = [sys.executable, "-m", "fractalcrush", "run", "--until-triangles", "10000"]
    subprocess.run([*cmd, "--out", str(run), "--no-figures", "--quiet"], check=True)

h = History.load(run / "history.npz")
print(h.fractal_dimension())
print(f"e = {h.void_ratio(k=3e-4, e0=0.7)[-1]:.3f} with K = 3e-4 (the run used its own K)")
plot.figure13(h, k=3e-4).savefig("figure13-k3e-4.pdf")

s = Sample.load(run / "checkpoint.fcs")
plot.figure12(s).savefig("figure12.svg")
print("wrote figure13-k3e-4.pdf and figure12.svg")

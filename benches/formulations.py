"""The two formulations side by side on the paper's scene: the paper's (a fresh trial every
pass, increments of 1.01 with the 2 % rule) and quenched strengths (drawn once, exact
event-driven compression), over many seeds.

    python benches/formulations.py [--seeds 10] [--until-triangles 130000] [--out docs]

Writes ``formulations.png`` (triangles, void ratio and U_c against stress, and the fractal
dimension) and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from fractalcrush import Sample

FORMULATIONS = {
    "paper (fresh trial every pass)": {},
    "quenched (strengths drawn once, event-driven)": {"strength": "quenched"},
    "quenched, paper-style increments (f = 1.01)": {
        "strength": "quenched",
        "stepping": "increments",
    },
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--until-triangles", type=int, default=130_000)
    p.add_argument("--out", default="docs")
    args = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    (ax_n, ax_e), (ax_u, ax_d) = axes
    rows = []
    dims = {}
    for c, (name, kw) in enumerate(FORMULATIONS.items()):
        finals, ds, ucs, es, times, sig = [], [], [], [], [], []
        for seed in range(args.seeds):
            s = Sample(seed=seed, **kw)
            t0 = time.perf_counter()
            h = s.compress(until_triangles=args.until_triangles)
            times.append(time.perf_counter() - t0)
            lbl = name if seed == 0 else None
            ax_n.plot(h.stress, h.n_triangles, c=f"C{c}", lw=0.8, alpha=0.6, label=lbl)
            ax_e.plot(h.stress, h.void_ratio(), c=f"C{c}", lw=0.8, alpha=0.6, label=lbl)
            ax_u.plot(h.stress, h.uniformity_coefficient(), c=f"C{c}", lw=0.8, alpha=0.6, label=lbl)
            fit = h.fractal_dimension()
            ds.append(fit.dimension)
            ucs.append(h.uniformity_coefficient()[-1])
            es.append(h.void_ratio()[-1])
            sig.append(h.stress[-1])
            finals.append(s.n_in_sample)
        dims[name] = ds
        rows.append((name, ds, ucs, es, sig, times))
    ax_d.boxplot(
        list(dims.values()), tick_labels=["paper", "quenched\nevents", "quenched\nincrements"]
    )
    ax_d.axhline(1.36, ls=":", c="grey", label="paper's 1.36")
    ax_d.legend(fontsize=8)
    ax_d.set_ylabel("fractal dimension D at the end")
    for ax, label in [
        (ax_n, "triangles in the sample"),
        (ax_e, "void ratio e (eq. (10))"),
        (ax_u, "uniformity coefficient U_c"),
    ]:
        ax.set_xscale("log")
        ax.set_xlabel("stress σ/σ0")
        ax.set_ylabel(label)
    ax_n.set_yscale("log")
    ax_n.legend(fontsize=8)
    fig.suptitle(
        f"The paper's scene, seeds 0–{args.seeds - 1}, to {args.until_triangles} triangles"
    )
    fig.tight_layout()
    os.makedirs(args.out, exist_ok=True)
    fig.savefig(os.path.join(args.out, "formulations.png"), dpi=110)

    def ms(v):
        return f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f}"

    print("| formulation | D | U_c | e | final stress σ/σ0 | wall s (median) |")
    print("|---|---|---|---|---|---|")
    for name, ds, ucs, es, sig, times in rows:
        print(
            f"| {name} | {ms(ds)} | {ms(ucs)} | {ms(es)} | {ms(sig)} "
            f"| {statistics.median(times):.3f} |"
        )


if __name__ == "__main__":
    main()

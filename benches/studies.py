"""The worked study of docs/studies.md, in one command: the fractal dimension D, the uniformity
coefficient U_c, the stress σ and the void ratio e at 10^5 triangles against the co-ordination
exponent a and the Weibull modulus m, in both formulations, 20 seeds per point
(benches/study_a_m.toml), and what it says of the paper's discussion.

    python benches/studies.py --out docs [--workers N] [--store DIR]
    python benches/studies.py --quick            # 3 seeds, 5,000 triangles, into fractalcrush-out/

Writes OUT/studies.md, OUT/studies.png and OUT/studies_summary.csv; the runs are kept in the
store (default fractalcrush-out/study-a-m, or -quick), so a killed study resumes where it was.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from fractalcrush import summarize_sweep, sweep
from fractalcrush.cli.sweep import _load_study
from fractalcrush.history import FRACTAL_MIN_ORDERS, FRACTAL_MIN_R2

STUDY = Path(__file__).with_name("study_a_m.toml")
#: U_c below which an array counts as uniform (the README's test of the paper's a = 0 claim;
#: a sample of one size has U_c = 1, the paper's initial triangles broken once ~1.4).
UNIFORM_UC = 2.5
#: The paper's fractal dimension for m = 5, a = 4.
PAPER_D = 1.36


def _ci(row, q: str, fmt: str = ".3g", missing: str = "–") -> str:
    m, lo, hi = row[f"{q}_mean"], row[f"{q}_lo"], row[f"{q}_hi"]
    if not math.isfinite(m):
        return missing
    if not math.isfinite(lo):
        return f"{m:{fmt}}"
    return f"{m:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _table(summary: pd.DataFrame, strength: str) -> list[str]:
    lines = [
        "| a | m | D [95 % CI] | runs with a fractal range | U_c | σ/σ0 | e | initial "
        "triangles intact |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, r in summary[summary.strength == strength].iterrows():
        lines.append(
            f"| {r.a:g} | {r.m:g} | {_ci(r, 'fractal_dimension', '.3f', 'no fractal range')} | "
            f"{round(r.is_fractal * r.n_runs)}/{r.n_runs} | {_ci(r, 'uniformity_coefficient')} | "
            f"{_ci(r, 'stress')} | {_ci(r, 'void_ratio', '.3f')} | "
            f"{_ci(r, 'intact_initial', '.2g')} |"
        )
    return lines


def _claims(summary: pd.DataFrame, runs: pd.DataFrame, n: int) -> list[str]:
    """Each claim of the paper's discussion on a and m, with its verdict computed from the
    intervals (nothing here is written in advance of the numbers)."""
    out = []
    s = summary
    # -- the effect of a -------------------------------------------------------------------
    zero = s[s.a == 0]
    intact0 = zero["intact_initial_hi"].fillna(zero["intact_initial_mean"]).max()
    uc0 = zero["uniformity_coefficient_hi"].max()
    holds = intact0 == 0 and uc0 < UNIFORM_UC
    out.append(
        '**a = 0: "the largest particles would always be the most susceptible to breakage '
        'under increasing macroscopic stress, leading to a uniform array of fine grains"** — '
        + ("holds" if holds else "does not hold")
        + f". At a = 0, for every m and both formulations, {'no' if intact0 == 0 else 'some'} "
        f"initial triangle is left at {n:,} triangles (largest upper bound {intact0:.2g}), and "
        f"U_c is at most {uc0:.3g} (upper 95 % bound over the six points; U_c < {UNIFORM_UC} "
        "taken as uniform): "
        + ", ".join(
            f"{r.strength} m = {r.m:g}: {_ci(r, 'uniformity_coefficient')}"
            for _, r in zero.iterrows()
        )
        + "."
    )
    # smallest a from which on some of the largest survive and the grading is wide
    parts, found = [], 0
    for (st, m), g in s.groupby(["strength", "m"], sort=False):
        g = g.sort_values("a")
        ok = g[(g.intact_initial_lo > 0) & (g.uniformity_coefficient_lo > UNIFORM_UC)]
        upward = len(ok) > 0 and (g.a >= ok.a.min()).sum() == len(ok)
        found += upward
        parts.append(f"{st} m = {m:g}: a ≥ {ok.a.min():g}" if upward else f"{st} m = {m:g}: none")
    fractal_from = []
    for (st, m), g in s.groupby(["strength", "m"], sort=False):
        g = g.sort_values("a")
        ok = g[g.is_fractal == 1]
        upward = len(ok) > 0 and (g.a >= ok.a.min()).sum() == len(ok)
        fractal_from.append(
            f"{st} m = {m:g}: a ≥ {ok.a.min():g}" if upward else f"{st} m = {m:g}: none"
        )
    verdict = (
        "holds, from a threshold of a on"
        if found == len(parts)
        else f"holds from a threshold in {found} of {len(parts)} (formulation, m) pairs"
    )
    out.append(
        '**Large a: "when the effect of the co-ordination number dominates over particle size '
        "... some of the largest particles remain intact under the protection of many "
        f'neighbours"** — {verdict}. The smallest a from which on the 95 % interval of the '
        "intact initial triangles excludes 0 and that of U_c excludes uniform "
        f"(> {UNIFORM_UC}): "
        + "; ".join(parts)
        + ". At a = 4 "
        + ", ".join(
            f"{r.strength} m = {r.m:g} keeps {_ci(r, 'intact_initial', '.2g')} of the 50"
            for _, r in s[s.a == 4].iterrows()
        )
        + ". The sizes have a fractal range in every seed only from "
        + "; ".join(fractal_from)
        + " (next section)."
    )
    # does U_c keep rising with a?
    peaks, falls_at_end = [], 0
    for (st, m), g in s.groupby(["strength", "m"], sort=False):
        g = g.sort_values("a")
        top = g.loc[g.uniformity_coefficient_mean.idxmax()]
        last = g.iloc[-1]
        falls = bool(last.uniformity_coefficient_hi < top.uniformity_coefficient_lo)
        falls_at_end += falls
        peaks.append(
            f"{st} m = {m:g}: {_ci(top, 'uniformity_coefficient')} at a = {top.a:g}"
            + (f", {_ci(last, 'uniformity_coefficient')} at a = {last.a:g}" if falls else "")
        )
    out.append(
        "**Does the grading keep widening as a grows?** The paper contrasts a = 0 with "
        "co-ordination dominating and says no more. U_c peaks at an intermediate a and is lower, "
        f"intervals apart, at a = {s.a.max():g} in {falls_at_end} of {len(peaks)} (formulation, "
        "m) pairs — ever more of the largest triangles are protected, so the fines come from "
        "ever fewer of them: " + "; ".join(peaks) + "."
    )
    paper = s[(s.a == 4) & (s.m == 5) & (s.strength == "paper")].iloc[0]
    inside = paper.fractal_dimension_lo <= PAPER_D <= paper.fractal_dimension_hi
    seeds_d = runs[runs.point == paper.point].fractal_dimension
    out.append(
        f'**"a fractal dimension of approximately {PAPER_D}" (m = 5, a = 4)** — at {n:,} '
        f"triangles (the paper stopped at about 130,000) D = "
        f"{_ci(paper, 'fractal_dimension', '.3f')} with the paper's strengths: "
        + (
            f"the interval contains {PAPER_D}."
            if inside
            else f"the 95 % interval of the mean excludes {PAPER_D}; single seeds range over "
            f"{seeds_d.min():.3f}–{seeds_d.max():.3f} (docs/model.md: D moves with the fit range "
            "more than with anything else, and the paper does not state its range)."
        )
    )
    # -- the effect of m -------------------------------------------------------------------
    same_d = {"paper": 0, "quenched": 0}
    same_uc = {"paper": 0, "quenched": 0}
    pairs = {"paper": 0, "quenched": 0}
    fractal_a = {"paper": 0, "quenched": 0}  # values of a where every m has a fractal range
    for (st, _a), g in s.groupby(["strength", "a"], sort=False):
        pairs[st] += 1
        if np.isfinite(g.fractal_dimension_mean).all():
            fractal_a[st] += 1
            same_d[st] += bool(g.fractal_dimension_lo.max() <= g.fractal_dimension_hi.min())
        same_uc[st] += bool(g.uniformity_coefficient_lo.max() <= g.uniformity_coefficient_hi.min())
    # m ln(σ/σ0) is the exponent eq. (1) sees: the same across m if m only rescales the stress
    ms = summarize_sweep(runs.assign(stress=runs.m * np.log(runs.stress)), ["a", "m", "strength"])
    spread = {}
    for st in pairs:
        g = ms[ms.strength == st].groupby("a")["stress_mean"]
        spread[st] = float(((g.max() - g.min()) / g.mean().abs()).max())
    negative = s[s.void_ratio_hi < 0]
    e_rises = {}
    for st in pairs:
        g = s[s.strength == st]
        lo_m = g[g.m == g.m.min()].set_index("a")["void_ratio_mean"]
        hi_m = g[g.m == g.m.max()].set_index("a")["void_ratio_mean"]
        e_rises[st] = int((hi_m > lo_m).sum())
    out.append(
        "**The effect of m.** The paper fixes m = 5 and draws nothing from m beyond eq. (1), "
        "the Weibull size effect (smaller grains survive better). In eq. (1) m multiplies only "
        "ln(σ/σ0), so at a given number of triangles it should set the stress, not the sizes. "
        "D agrees across m (all intervals overlap) at "
        + " and ".join(
            f"{same_d[st]} of the {fractal_a[st]} values of a with a fractal range ({st})"
            for st in pairs
        )
        + ", U_c at "
        + " and ".join(f"{same_uc[st]} of {pairs[st]} ({st})" for st in pairs)
        + f". The final stress spans {s.stress_mean.min():.3g} to {s.stress_mean.max():.3g} σ0 "
        "over the study, while m ln(σ/σ0), the exponent eq. (1) sees, differs across m by at "
        "most "
        + " and ".join(f"{100 * spread[st]:.0f} % ({st})" for st in spread)
        + " of its mean at any a. With quenched strengths the order of events does not depend "
        "on m at all (docs/model.md), only where the record step stops; with the paper's, a "
        "larger m means fewer increments (σ^m grows by 1.01^m a step), so fewer fresh trials "
        "to reach the same count. The void ratio, eq. (10), charges each split K/σ, and m "
        "sets the stress at which the splits happen: e at "
        f"m = {s.m.max():g} is above e at m = {s.m.min():g} for "
        + " and ".join(f"{e_rises[st]} of {pairs[st]} values of a ({st})" for st in pairs)
        + ", so e is not comparable across m"
        + (
            "; with the paper's K = 5·10^−4 σ0, chosen for its scene, it even goes below 0 (the "
            "interval entirely), the work equation having no floor, at "
            + ", ".join(f"{r.strength} a = {r.a:g}, m = {r.m:g}" for _, r in negative.iterrows())
            if len(negative)
            else ""
        )
        + "."
    )
    return out


def _no_fractal(summary: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    lines = []
    for _, r in summary[summary.is_fractal < 1].iterrows():
        g = runs[runs.point == r.point]
        bad = g[~g.is_fractal.astype(bool)]
        reason = bad.fit_reason.str.split(":").str[0].value_counts().index[0]
        lines.append(
            f"| {r.strength} | {r.a:g} | {r.m:g} | {len(bad)}/{len(g)} | "
            f"{_ci(r, 'fit_slope', '.2f')} | {_ci(r, 'fit_r2', '.3f')} | {reason} |"
        )
    if not lines:
        return ["Every run has a fractal range."]
    return [
        "| formulation | a | m | runs without | fitted slope | R² | most common reason |",
        "|---|---|---|---|---|---|---|",
        *lines,
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", type=Path, default=None, help="default: fractalcrush-out/studies")
    p.add_argument("--store", type=Path, default=None, help="the sweep's store")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--quick", action="store_true", help="3 seeds, 5,000 triangles")
    args = p.parse_args()
    quick = "-quick" if args.quick else ""
    out = args.out or Path(f"fractalcrush-out/studies{quick}")
    if args.quick and out.resolve() == (Path(__file__).parent.parent / "docs").resolve():
        p.error("--quick writes elsewhere than docs/")
    store = args.store or Path(f"fractalcrush-out/study-a-m{quick}")
    study = _load_study(STUDY)
    if args.quick:
        study.update(seeds=list(range(3)), until_triangles=5000)
    parameters, seeds = study.pop("parameters"), study.pop("seeds")
    from fractalcrush import read_sweep

    ran = not (store / "sweep.json").exists() or len(read_sweep(store)) < (
        len(seeds) * math.prod(len(v) for v in parameters.values())
    )
    t0 = time.perf_counter()
    runs = sweep(parameters, seeds, workers=args.workers, out=store, **study)
    wall = time.perf_counter() - t0
    swept = list(parameters)
    summary = summarize_sweep(runs, swept)
    out.mkdir(parents=True, exist_ok=True)
    summary.to_csv(out / "studies_summary.csv", index=False)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fractalcrush import plot

    fig = plot.figure_sweep(summary, swept)
    fig.savefig(out / "studies.png", dpi=90)
    plt.close(fig)

    per_point = runs.groupby("point")["wall_time_s"].mean()
    slow = summary.set_index("point").loc[per_point.idxmax()]
    n = study["until_triangles"]
    failed = int((runs.stopped_by == "error").sum())
    md = [
        "# A worked study: the effects of a and m",
        "",
        f"Produced by `python benches/studies.py{' --quick' if quick else ''} --out {out}` "
        f"({len(runs)} runs, {runs.wall_time_s.sum():.0f} s of compression summed over the "
        f"runs{f', this call {wall:.0f} s' if ran else ', read from the store'}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}). The study is `benches/study_a_m.toml`; "
        f"`fractalcrush sweep benches/study_a_m.toml --out DIR` gives the same table, "
        "`summary.csv` and figure without this page.",
        "",
        f"Each point: the paper's 5 × 5 grid compressed until {n:,} triangles, seeds "
        f"0–{len(seeds) - 1}, for a ∈ {{{', '.join(f'{v:g}' for v in parameters['a'])}}} × "
        f"m ∈ {{{', '.join(f'{v:g}' for v in parameters['m'])}}}, with the paper's strengths "
        '(`strength="paper"`: a fresh trial every pass, the paper\'s procedure) and quenched '
        'strengths (`strength="quenched"`: drawn once, event-driven; docs/model.md). Values '
        "are means across seeds with the 95 % confidence interval of the mean (Student's t); "
        "σ is the stress of the last increment, e the void ratio of eq. (10) with K = 5·10^−4 "
        "σ0 and e0 = 0.7, D the fit of `History.fractal_dimension()` (size orders 0 to the "
        "order of d10). A run has a fractal range when 0 < D ≤ 2, "
        f"R² ≥ {FRACTAL_MIN_R2:g} and the fit spans at least {FRACTAL_MIN_ORDERS} populated "
        "size orders (`FractalFit.is_fractal`, docs/model.md); D is averaged over the runs "
        f"that have one. {failed} runs failed. The slowest point, "
        f"{slow.strength} a = {slow.a:g}, m = {slow.m:g}, takes {per_point.max():.3f} s a run "
        f"(the fastest {per_point.min():.3f} s, the median {per_point.median():.3f} s)"
        + (
            ": markedly slower than the rest."
            if per_point.max() > 5 * per_point.median()
            else ": no point is markedly slower than the rest."
        ),
        "",
        "![D, U_c, σ and e against a, m and the formulation](studies.png)",
        "",
        "## What holds of the paper's discussion",
        "",
    ]
    for c in _claims(summary, runs, n):
        md += [f"- {c}", ""]
    md += ["## Where the fit has no fractal range", ""]
    md += _no_fractal(summary, runs)
    bad = summary[summary.is_fractal < 1]
    poor = bad[bad.fit_r2_mean < FRACTAL_MIN_R2]
    steep = bad[bad.fit_r2_mean >= FRACTAL_MIN_R2]
    md += [
        "",
        "A 2-D packing cannot have D > 2 (D = 2 fills the plane with ever finer grains). Where "
        "R² is also poor on average ("
        + (
            ", ".join(f"{r.strength} a = {r.a:g}, m = {r.m:g}" for _, r in poor.iterrows())
            or "none"
        )
        + ") the sizes bunch into a few orders and log N(≥ d) against log d is no line at all; "
        "where the line is good but steeper than 2 ("
        + (
            ", ".join(f"{r.strength} a = {r.a:g}, m = {r.m:g}" for _, r in steep.iterrows())
            or "none"
        )
        + ") the counts are a power law that no fractal packing has. Either way the fitted "
        "slope is a number, not a fractal dimension, and the sweep marks it (`is_fractal`, "
        "`fit_reason`).",
        "",
    ]
    for st in ("paper", "quenched"):
        md += [f"## {st.capitalize()} strengths", ""] + _table(summary, st) + [""]
    (out / "studies.md").write_text("\n".join(md))
    print(f"{len(runs)} runs in {wall:.1f} s; {out / 'studies.md'} written")


if __name__ == "__main__":
    main()

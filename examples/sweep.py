"""A small parameter study: the co-ordination exponent a and the Weibull modulus m, 3 seeds per
point, each run to 10,000 triangles on a local process pool, stored in study/ so that running
the script again runs only what is missing.

    python examples/sweep.py              # writes study/, summary.csv and figure_sweep.png
"""

from fractalcrush import plot, summarize_sweep, sweep

# The sweep's own pool (loky) does not import this file, so the guard is not needed for it;
# it is kept as the habit of any script that starts processes (a Dask LocalCluster needs it).
if __name__ == "__main__":
    runs = sweep(
        {"a": [0, 2, 4], "m": [2, 5]},
        seeds=range(3),
        until_triangles=10_000,
        workers=2,
        out="study",
    )
    summary = summarize_sweep(runs)
    summary.to_csv("summary.csv", index=False)
    print(summary[["a", "m", "n_runs", "fractal_dimension_mean", "uniformity_coefficient_mean"]])
    plot.figure_sweep(summary, ["a", "m"]).savefig("figure_sweep.png", dpi=120)
    print("wrote study/, summary.csv and figure_sweep.png")

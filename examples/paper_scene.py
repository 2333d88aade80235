"""The paper's scene (Robertson, Bolton & McDowell 1997): a 5 x 5 grid, m = 5, a = 4,
compressed to about 130,000 triangles; prints what it finds and draws Figures 12 and 13.

    python examples/paper_scene.py        # writes figure12.png and figure13.png here
"""

from fractalcrush import Sample, plot

s = Sample(grid=(5, 5), m=5.0, a=4.0, seed=0)
h = s.compress(until_triangles=130_000)

print(s)
print(h.fractal_dimension())
print(f"U_c = {h.uniformity_coefficient()[-1]:.1f}")
print(f"e = {h.void_ratio(k=5e-4, e0=0.7)[-1]:.3f}  (eq. (10), K = 5e-4 σ0, e0 = 0.7)")
print(f"final stress {h.stress[-1]:.2f} σ0 after {len(h)} increments")

plot.figure12(s).savefig("figure12.png", dpi=150)
plot.figure13(h).savefig("figure13.png", dpi=120)
print("wrote figure12.png and figure13.png")

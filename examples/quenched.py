"""The paper's scene with quenched strengths: each triangle draws its strength once and breaks
when the stress reaches it, one at a time (the exact event-driven formulation), beside the
paper's formulation with the same seed. The tutorial draws the quenched run's Figure 13.

    python examples/quenched.py
"""

from fractalcrush import Sample

for preset in ["paper-1997", "quenched"]:
    s = Sample.from_preset(preset, seed=0)
    h = s.compress(until_triangles=130_000)
    print(f"{preset:10s} {h.fractal_dimension()}")
    uc, stress = h.uniformity_coefficient()[-1], h.stress[-1]
    print(f"{'':10s} U_c = {uc:.1f}, final stress {stress:.2f} σ0")
    print(f"{'':10s} {len(h)} increments, {s.n_in_sample:,} triangles")

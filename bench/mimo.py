"""Benchmark of qftlab.mimo on the paper's 2 × 2 family.

Prints the median wall time of ``robustly_stable`` (characteristic polynomial of
det(I + P G) and its roots) for 10^4 random matrix samples of the paper's independent element
intervals with the published PIDs, of ``closed_loop`` (all four |t_ij| at 121 frequencies)
for the same samples, and the accuracy of a stability bound on q_ii for several samplings
against a dense reference (largest top-edge difference over the phases, dB, per design
frequency). Asserts nothing. The last line is one JSON object.
"""

import json
import time

import numpy as np

from qftlab import bounds, mimo, paper, specs

RUNS = 5


def median_time(fn, runs=RUNS):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main():
    pub = paper.load()
    e = pub.elements
    el = [[e["P11"], e["P12"]], [e["P21"], e["P22"]]]
    P = mimo.PlantMatrix.from_elements(el, n_random=10_000, seed=1, corners=False,
                                       nominal="first")
    G = [pub.controllers[1], pub.controllers[2]]
    F = [pub.prefilter_tf(1), pub.prefilter_tf(2)]
    w = np.logspace(-2, 4, 121)
    res = mimo.robustly_stable(P, G)
    t_stab = median_time(lambda: mimo.robustly_stable(P, G))
    t_cl = median_time(lambda: mimo.closed_loop(P, G, F, w))
    print(f"robustly_stable, {P.n_samples} samples: {t_stab * 1e3:.1f} ms "
          f"(stable={res.stable}, worst real part {res.worst_real_part:.4f} 1/s)")
    print(f"closed_loop, {P.n_samples} samples x {w.size} frequencies: {t_cl * 1e3:.1f} ms")

    wd = pub.design_frequencies
    st = specs.RobustStability(pub.stability_margin)
    ref = mimo.PlantMatrix.from_elements(el, n_random=40_000, seed=7, edge_points=9)
    top_ref = [bounds.compute_bounds(mimo.equivalent_templates(ref, wd, i), st).upper_db
               for i in (0, 1)]
    acc = {}
    for label, kw in [("corners+1000", {"n_random": 1000}),
                      ("corners+edges5+1000", {"n_random": 1000, "edge_points": 5})]:
        Ps = mimo.PlantMatrix.from_elements(el, seed=0, **kw)
        err = [np.nanmax(np.abs(bounds.compute_bounds(mimo.equivalent_templates(Ps, wd, i),
                                                      st).upper_db - top_ref[i]), axis=1)
               for i in (0, 1)]
        acc[label] = {"n": Ps.n_samples, "q11_db": np.round(err[0], 2).tolist(),
                      "q22_db": np.round(err[1], 2).tolist()}
        print(f"stability bound on q_ii, {label} ({Ps.n_samples} samples) vs "
              f"{ref.n_samples}: q11 {acc[label]['q11_db']} dB, q22 {acc[label]['q22_db']} dB")
    print(json.dumps({"robustly_stable_1e4_s": round(t_stab, 4),
                      "closed_loop_1e4x121_s": round(t_cl, 4), "stability_bound_accuracy": acc}))


if __name__ == "__main__":
    main()

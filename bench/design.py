"""Benchmark of the automatic design (qftlab.design.optimal_controller) per controller structure.

Problem: the QFT toolbox manual's second example (the textbook problem of
``tests/test_textbook.py``): ``P = k a/(s(s+a))``, ``k, a in [1, 10]`` on ``grid(41)``, design
frequencies {0.1, 0.5, 1, 2, 10, 15, 100} rad/s, ``|T| <= 1.2`` and tracking at the first
five with the manual's ``Tu``, ``Tl``. With ``--arm`` also the paper's two loops as the first,
non-sequential pass of notebook 05's design (``qftlab.arm.problem``: equivalent plants q_ii
of the 2 x 2 family, every spec of the design; the refinement pass repeats such a design
on the plants the other loop leaves).

For each structure it prints the wall time of one ``optimal_controller`` call with the
default budget (differential evolution, gain solve, polish, verification), the optimum's
high-frequency gain and ``|G(j omega_hf)|``, and, as the baseline run in the same process,
the same call with a five times larger search (``maxiter`` x 2.5, ``popsize`` x 2): the
ratio of times and of the gains says what the default budget buys and whether
it misses a better optimum. A structure without a design (the PI) reports the time to the
``InfeasibleDesignError`` and its message.

Asserts nothing. The last line is one JSON object.
"""

import argparse
import json
import time

import control
import numpy as np

from qftlab import bounds, design, mimo, specs
from qftlab.arm import problem as arm
from qftlab.arm import study
from qftlab.plant import ParametricPlant
from qftlab.structures import FixedStructure, PIDStructure
from qftlab.templates import templates

W = np.array([0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 100.0])
TU = control.tf([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = control.tf([120.0], [1.0, 17.0, 82.0, 120.0])

STRUCTURES = {
    "PID (real zeros, eq. 11)": PIDStructure(zeros="real"),
    "PID (any zeros, eq. 9)": PIDStructure(zeros="any"),
    "filtered PID (free filter)": PIDStructure(zeros="real", derivative_filter="free"),
    "kc(s+z)/((s+p1)(s+p2))": FixedStructure(zeros=1, poles=2),
    "lead": FixedStructure.lead(),
    "PI": PIDStructure(kind="pi"),
}
DEFAULT = dict(maxiter=40, popsize=12)
LARGE = dict(maxiter=100, popsize=24)


def textbook():
    plant = ParametricPlant.rational(lambda k, a: ([k * a], [1.0, a, 0.0]),
                                     {"k": (1.0, 10.0), "a": (1.0, 10.0)},
                                     nominal={"k": 1.0, "a": 1.0})
    tpl = templates(plant, W, plant.grid(41))
    b = bounds.compute_all(tpl, [specs.RobustStability(1.2),
                                 specs.Tracking.from_models(TU, TL, omega=W[:5])])
    return plant, tpl, b


def timed(tpl, b, plant, structure, **kw):
    t0 = time.perf_counter()
    try:
        d = design.optimal_controller(tpl, b, plant, structure, **kw)
    except design.InfeasibleDesignError as err:
        return {"seconds": time.perf_counter() - t0, "infeasible": str(err).split("\n")[0]}
    return {"seconds": time.perf_counter() - t0, "gain": d.high_frequency_gain,
            "relative_degree": d.relative_degree, "omega_hf": d.omega_hf,
            "gain_at_omega_hf": d.gain_at_omega_hf,
            "max_T": d.verification.robust_stability_peak,
            "worst_margin_db": d.verification.worst_margin_db,
            "evaluations": d.info.get("evaluations")}


def run_case(name, tpl, b, plant, structures, large=True, **extra):
    rows = []
    for label, structure in structures.items():
        row = {"case": name, "structure": label, **timed(tpl, b, plant, structure,
                                                         **DEFAULT, **extra)}
        if large and "gain" in row:
            base = timed(tpl, b, plant, structure, **LARGE, **extra)
            row["baseline_seconds"] = base["seconds"]
            row["baseline_gain"] = base.get("gain")
            row["time_ratio"] = row["seconds"] / base["seconds"]
            if base.get("gain"):
                row["gain_ratio"] = row["gain"] / base["gain"]
        rows.append(row)
        if "gain" in row:
            text = (f"{name:9s} {label:28s} {row['seconds']:6.2f} s  gain {row['gain']:.5g} "
                    f"(r = {row['relative_degree']}), |G(j{row['omega_hf']:g})| "
                    f"{row['gain_at_omega_hf']:.4g}, max|T| {row['max_T']:.5f}, "
                    f"worst margin {row['worst_margin_db']:.3f} dB")
            if "baseline_seconds" in row:
                text += (f"; 5x search {row['baseline_seconds']:.2f} s, time ratio "
                         f"{row['time_ratio']:.2f}, gain ratio {row.get('gain_ratio', np.nan):.4f}")
        else:
            text = f"{name:9s} {label:28s} {row['seconds']:6.2f} s  infeasible: {row['infeasible']}"
        print(text, flush=True)
    return rows


def arm_cases():
    """The paper's loops as the first pass of notebook 05's design (non-sequential, eq. 9's
    PID)."""
    prob = arm.arm_problem(n_random=study.DESIGN_RANDOM)
    rows = []
    for loop in (0, 1):
        plant = mimo.equivalent_plant(prob.P, loop)
        tpl = templates(plant, prob.omega, mimo.loop_family(plant, prob.P))
        b = bounds.compute_all(tpl, prob.spec_set(loop))
        rows += run_case(f"arm q{loop + 1}{loop + 1}", tpl, b, plant,
                         {"PID (any zeros, eq. 9)": PIDStructure(zeros="any")}, large=False,
                         min_gain_reduction_db=study.GAIN_REDUCTION_DB)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--arm", action="store_true", help="also the paper's two loops")
    parser.add_argument("--no-baseline", action="store_true", help="skip the 5x searches")
    args = parser.parse_args()
    t0 = time.perf_counter()
    plant, tpl, b = textbook()
    print(f"textbook templates + bounds: {time.perf_counter() - t0:.2f} s", flush=True)
    rows = run_case("textbook", tpl, b, plant, STRUCTURES, large=not args.no_baseline)
    if args.arm:
        rows += arm_cases()
    print(json.dumps({"rows": rows}, default=float))


if __name__ == "__main__":
    main()

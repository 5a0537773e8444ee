"""Benchmark of the nonlinear closed loop (qftlab.arm.simulate.closed_loop) and its campaign.

Prints, in one process:

* the median wall and CPU time of one 6 s run of the nonlinear closed loop (the paper's
  design on the ellipse, output every 1 ms) with the fixed-step ROS4 of today, beside the
  baseline: the implementation before it (adaptive LSODA, rtol 1e-6, with the analytic
  Jacobian), loaded from git (``--baseline REV``, default the commit before ROS4) into this
  process, and their ratio;
* runs per second of a Monte-Carlo campaign (``nonlinear.monte_carlo``: both paths, 32 arms)
  on one process and on two joblib workers, the worker pool started beforehand;
* with ``--notebook`` the wall time of notebook 07 and with ``--workbook`` of the whole
  workbook, each executed as ``python -m qftlab.workbook`` executes it (in place).

Asserts nothing. The last line is one JSON object with the figures (null where not measured).
Goals: 50 ms per run, notebook 07 within about 20 s, the workbook within 120 s on 2 cores.
"""

import argparse
import json
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

from qftlab import paper
from qftlab.arm import nonlinear, paths, robot, simulate
from qftlab.controllers import Prefilter

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "5b66bfa"  # the last commit with the adaptive LSODA closed loop
RUNS = 7


def median_time(fn, runs=RUNS):
    """Median wall and process-CPU time of ``fn()`` (s); on a loaded machine the CPU time
    is the fairer figure."""
    wall_t, cpu_t = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall_t.append(time.perf_counter() - t)
        cpu_t.append(time.process_time() - c)
    return float(np.median(wall_t)), float(np.median(cpu_t))


def wall(cmd):
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def baseline_module(rev):
    """``qftlab/arm/simulate.py`` of git revision ``rev`` as a module of this process, or
    ``None`` when git or the revision is not there."""
    try:
        src = subprocess.run(["git", "show", f"{rev}:qftlab/arm/simulate.py"], cwd=ROOT,
                             check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    mod = types.ModuleType("qftlab.arm.simulate_baseline")
    mod.__package__ = "qftlab.arm"
    exec(compile(src, f"{rev}:qftlab/arm/simulate.py", "exec"), mod.__dict__)
    return mod


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help="git revision of the baseline")
    parser.add_argument("--notebook", action="store_true", help="also time notebook 07")
    parser.add_argument("--workbook", action="store_true", help="also time the whole workbook")
    parser.add_argument("--arms", type=int, default=32, help="arms of the campaign sample")
    args = parser.parse_args()
    published = paper.load()
    arm = robot.TwoLinkArm(**published.robot)
    G = dict(published.controllers)
    F = {j: Prefilter(*published.prefilters[j]) for j in (1, 2)}
    traj = paths.cartesian_to_joint(arm, paths.ellipse_path())
    new = median_time(lambda: simulate.closed_loop(arm, traj, G, F))
    print(f"one 6 s run, ROS4 (fixed 4 ms): {1e3 * new[0]:6.1f} ms wall, {1e3 * new[1]:6.1f} ms CPU")
    base = None
    old = baseline_module(args.baseline)
    if old is not None:
        base = median_time(lambda: old.closed_loop(arm, traj, G, F))
        print(f"one 6 s run, baseline {args.baseline} (LSODA rtol 1e-6): {1e3 * base[0]:6.1f} ms "
              f"wall, {1e3 * base[1]:6.1f} ms CPU; ratio baseline/ROS4 {base[1] / new[1]:.2f} (CPU)")
    design_ = {j: (G[j], F[j]) for j in (1, 2)}
    rates = {}
    for jobs in (1, 2):
        # warm-up: the worker pool starts (and imports qftlab) once, as in a long campaign
        nonlinear.monte_carlo(design_, n=2, seed=1, n_jobs=jobs)
        t = time.perf_counter()
        mc = nonlinear.monte_carlo(design_, n=args.arms, seed=0, n_jobs=jobs)
        rates[jobs] = len(mc) / (time.perf_counter() - t)
        print(f"campaign sample, {len(mc)} runs on {jobs} worker(s): {rates[jobs]:.1f} runs/s")
    print(f"cores: {os.cpu_count()}; load average {os.getloadavg()[0]:.2f} (other work on the "
          "machine slows every figure)")
    nb07 = wall([sys.executable, "-m", "qftlab.workbook", "--only", "07"]) if args.notebook else None
    if nb07 is not None:
        print(f"notebook 07: {nb07:.1f} s")
    whole = wall([sys.executable, "-m", "qftlab.workbook"]) if args.workbook else None
    if whole is not None:
        print(f"whole workbook: {whole:.1f} s")
    print(json.dumps({"run_6s_ms": round(1e3 * new[0], 1), "run_6s_cpu_ms": round(1e3 * new[1], 1),
                      "baseline_6s_cpu_ms": None if base is None else round(1e3 * base[1], 1),
                      "runs_per_s_1": round(rates[1], 1), "runs_per_s_2": round(rates[2], 1),
                      "notebook07_s": None if nb07 is None else round(nb07, 1),
                      "workbook_s": None if whole is None else round(whole, 1)}))


if __name__ == "__main__":
    main()

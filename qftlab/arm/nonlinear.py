"""The design on the nonlinear arm: runs along paths, model errors, Monte Carlo.

A two-joint design (a controller and a prefilter per joint, e.g. :func:`qftlab.document.read_design`
of ``data/design.json``) is run in the nonlinear closed loop of
:func:`qftlab.arm.simulate.closed_loop` along Cartesian paths, the reference always from the
nominal arm and the loop closed around an arm with other parameters (:func:`nonlinear_run`,
:func:`nonlinear_runs`), and over a campaign of random arms spread over local cores or a
cluster by joblib (:func:`monte_carlo`, :func:`campaign`; summaries by
:func:`campaign_summary` and :func:`convergence`). The metrics of a run are
:func:`qftlab.arm.simulate.run_metrics`. Angles in rad, times in s, torques in N·m.

The committed campaign of notebook 07 is re-run by one command (a few minutes on two cores)::

    python -m qftlab.arm.nonlinear --full          # writes data/monte_carlo.csv and
                                                   # data/monte_carlo_meta.json
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time

import numpy as np
import pandas as pd

from .. import __version__, io, paper
from .. import _validate as V
from ..controllers import Prefilter
from ..document import read_design
from .paths import arbitrary_path, cartesian_to_joint, ellipse_path
from .robot import TwoLinkArm
from .simulate import DEFAULT_STEP, closed_loop, run_batch, run_metrics

__all__ = ["ERROR_TARGETS", "MONTE_CARLO_BOX", "campaign", "campaign_designs",
           "campaign_summary", "convergence", "corner_arms", "design_record", "main",
           "monte_carlo",
           "nonlinear_run", "nonlinear_runs", "random_arms", "read_campaign"]

#: The paper's joint-error levels (rad): within about ±1.5e-3 on the ellipse (Fig. 14) and
#: ±4e-3 on the arbitrary path (Fig. 16).
ERROR_TARGETS = {"ellipse": 1.5e-3, "arbitrary": 4e-3}
#: The parameter box of the Monte-Carlo campaign, as factors on the nominal arm: masses
#: ±50 % (the paper's largest model error), lengths ±20 %. The link inertias (uniform rods,
#: m l²/12 about the centre) follow from them; friction is not modelled.
MONTE_CARLO_BOX = {"m1": (0.5, 1.5), "m2": (0.5, 1.5), "l1": (0.8, 1.2), "l2": (0.8, 1.2)}
#: Arms per joblib task: one task builds the command once and runs these arms.
CHUNK = 16
CAMPAIGN_FILE, CAMPAIGN_META = "monte_carlo.csv", "monte_carlo_meta.json"
#: Relative tolerance at which the designs recorded with a committed campaign must equal the
#: designs it is read for (:func:`read_campaign`): a design changed since the campaign ran
#: makes the committed result stale.
CAMPAIGN_DESIGN_RTOL = 1e-6
#: Significant digits of the campaign's numbers (the closed loop's discretisation error is
#: below 1e-4 relative; round-off moves them by about 1e-11).
CAMPAIGN_DIGITS = 5


def _split_design(design, name="design"):
    """``({1: controller, 2: controller}, {1: prefilter, 2: prefilter})`` of a design."""
    if not isinstance(design, dict) or not design:
        raise TypeError(f"{name} must be a dict joint -> (controller, prefilter), e.g. "
                        "{1: ..., 2: ...}")
    if set(design) != {1, 2}:
        raise ValueError(f"{name} must have the joints of a two-joint design [1, 2], got "
                         f"{sorted(design, key=str)}")
    for j, pair in design.items():
        if not (isinstance(pair, tuple) and len(pair) == 2):
            raise TypeError(f"{name}[{j}] must be (controller, prefilter), as read_design "
                            "returns")
    return {j: design[j][0] for j in (1, 2)}, {j: design[j][1] for j in (1, 2)}


def nonlinear_run(design, arm, path, gain_scale: float = 1.0, plant=None,
                  **kw) -> pd.DataFrame:
    """The nonlinear closed loop of one design along one Cartesian path.

    The desired joint trajectory is the path through the inverse kinematics of the nominal
    ``arm``; it belongs to the controller's side, which stays fixed (reference, prefilter,
    controller). The loop is closed around ``plant`` (default ``arm``), e.g. an arm with
    heavier links: the model error. The frame's desired tip ``x_d, y_d`` is the plant's tip on
    the reference, which is the desired path unless the plant's lengths differ from the
    nominal ones.

    Parameters
    ----------
    design : dict {1: (controller, prefilter), 2: (controller, prefilter)}
        E.g. :func:`qftlab.document.read_design` of ``data/design.json``.
    arm : qftlab.arm.robot.TwoLinkArm
        The nominal arm (inverse kinematics of the reference).
    path : qftlab.arm.paths.CartesianPath
    gain_scale : float
        Factor on the controllers' output.
    plant : qftlab.arm.robot.TwoLinkArm, optional
        The arm the loop is closed around; default ``arm``.
    **kw
        Passed to :func:`qftlab.arm.simulate.closed_loop` (``integral0``, ``step``, ...).

    Returns
    -------
    pandas.DataFrame
        The frame of :func:`qftlab.arm.simulate.closed_loop`.
    """
    G, F = _split_design(design)
    if plant is not None:
        V.instance(plant, TwoLinkArm, "plant", "a qftlab.arm.robot.TwoLinkArm")
    traj = cartesian_to_joint(arm, path)
    return closed_loop(arm if plant is None else plant, traj, G, F, gain_scale=gain_scale,
                       **kw)


def nonlinear_runs(designs, arm, paths_, param_scales=(1.0,), gain_scales=(1.0,),
                   cases=None, keep_frames: bool = True, scaled=("m1", "m2", "l1", "l2"),
                   **kw):
    """Runs of several designs over paths, model errors and gain changes.

    Parameters
    ----------
    designs : dict name -> design
        E.g. ``{"paper": ..., "workbook": ...}``, each as for :func:`nonlinear_run`.
    arm : qftlab.arm.robot.TwoLinkArm
        The nominal arm; a ``param_scale`` multiplies its parameters ``scaled``
        (``arm.scaled``).
    paths_ : sequence of qftlab.arm.paths.CartesianPath
    param_scales, gain_scales : sequences of float
        Every combination is run, unless ``cases`` gives the ``(param_scale, gain_scale)``
        pairs explicitly.
    keep_frames : bool
        Keep every run's time history.
    scaled : sequence of str
        The parameters a ``param_scale`` multiplies: ``("m1", "m2")`` for the masses (and the
        link inertias with them) at nominal lengths, the default for masses and lengths.
    **kw
        Passed to :func:`qftlab.arm.simulate.closed_loop`.

    Returns
    -------
    table : pandas.DataFrame
        One row per run: ``design, path, scaled`` (the scaled parameters joined by ``+``),
        ``param_scale, gain_scale`` and the metrics :data:`qftlab.arm.simulate.RUN_METRICS`.
    frames : dict
        ``(design, path, param_scale, gain_scale)`` -> frame (empty if not kept).
    """
    if not isinstance(designs, dict) or not designs:
        raise TypeError("designs must be a dict name -> design")
    for name, d in designs.items():
        _split_design(d, f"designs[{name!r}]")
    if isinstance(paths_, (str, bytes)) or not isinstance(paths_, (list, tuple)):
        raise TypeError(f"paths_ must be a sequence of CartesianPath, got {type(paths_).__name__}")
    V.instance(keep_frames, (bool, np.bool_), "keep_frames", "True or False")
    if isinstance(scaled, (str, bytes)) or not isinstance(scaled, (list, tuple)) or not all(
            isinstance(p, str) for p in scaled) or not scaled:
        raise TypeError(f"scaled must be a sequence of parameter names such as ('m1', 'm2'), "
                        f"got {scaled!r}")
    if set(scaled) - {"m1", "m2", "l1", "l2", "g"}:
        raise ValueError(f"scaled may name only m1, m2, l1, l2, g; got {scaled!r}")
    if cases is None:
        ps = V.real_array(param_scales, "param_scales", ndim=1, what="positive factors")
        gs = V.real_array(gain_scales, "gain_scales", ndim=1, what="positive factors")
        cases = [(p, g) for p in ps for g in gs]
    else:
        c = V.real_array(cases, "cases", ndim=2, what="(param_scale, gain_scale) pairs")
        if c.shape[1] != 2:
            raise ValueError(f"cases must be (param_scale, gain_scale) pairs, got shape {c.shape}")
        cases = [tuple(r) for r in c]
    if any(not (p > 0 and g > 0) for p, g in cases):
        raise ValueError("param_scales, gain_scales (and cases) must be positive factors")
    rows, frames = [], {}
    for name, d in designs.items():
        for path in paths_:
            for p, g in cases:
                plant = arm.scaled(p, params=tuple(scaled)) if p != 1 else arm
                f = nonlinear_run(d, arm, path, gain_scale=g, plant=plant, **kw)
                key = (name, path.name, float(p), float(g))
                rows.append({"design": name, "path": path.name, "scaled": "+".join(scaled),
                             "param_scale": float(p), "gain_scale": float(g),
                             **run_metrics(f)})
                if keep_frames:
                    frames[key] = f
    return pd.DataFrame(rows), frames


# ================================================================================ Monte Carlo
def _box(box):
    box = V.mapping(box, "box", "a dict parameter -> (low, high) factors")
    out = {}
    for p, lohi in box.items():
        if p not in {"m1", "m2", "l1", "l2", "g"}:
            raise ValueError(f"box may name only m1, m2, l1, l2, g; got {p!r}")
        lo, hi = (V.real(v, f"box[{p!r}]", positive=True) for v in _pair(lohi, p))
        if not lo <= hi:
            raise ValueError(f"box[{p!r}] must be (low, high) with low <= high, got {lohi!r}")
        out[p] = (lo, hi)
    if not out:
        raise ValueError("box must name at least one parameter")
    return out


def _pair(lohi, p):
    if isinstance(lohi, (str, bytes)) or not hasattr(lohi, "__len__") or len(lohi) != 2:
        raise TypeError(f"box[{p!r}] must be a pair (low, high) of factors, got {lohi!r}")
    return lohi


def random_arms(n: int, seed: int, box=None) -> pd.DataFrame:
    """``n`` random arms: each parameter's factor uniform in its ``box`` range, independent.

    Parameters
    ----------
    n : int
        Number of arms (>= 1).
    seed : int
        Seed of ``numpy.random.default_rng``; all draws are made up front, so the arms do
        not depend on how the runs are spread.
    box : dict parameter -> (low, high), optional
        Factors on the nominal arm; default :data:`MONTE_CARLO_BOX`.

    Returns
    -------
    pandas.DataFrame
        ``run`` (0 .. n−1), ``kind`` ("random") and one factor column per parameter (rounded
        to 1e-4).
    """
    box = _box(MONTE_CARLO_BOX if box is None else box)
    n = V.integer(n, "n", minimum=1)
    if n > 10**6:
        raise ValueError(f"n must be at most 10**6 random arms, got {n}")
    seed = V.integer(seed, "seed", minimum=0)
    lo = np.array([v[0] for v in box.values()])
    hi = np.array([v[1] for v in box.values()])
    # factors rounded to 1e-4, so that the arms written to a file (five digits) are the
    # arms simulated
    draws = np.round(lo + (hi - lo) * np.random.default_rng(seed).random((n, len(box))), 4)
    out = pd.DataFrame(draws, columns=list(box))
    out.insert(0, "kind", "random")
    out.insert(0, "run", np.arange(n))
    return out


def corner_arms(box=None, start: int = 0) -> pd.DataFrame:
    """Every corner of the parameter box (``2^k`` arms for ``k`` parameters).

    Parameters
    ----------
    box : dict parameter -> (low, high), optional
        Default :data:`MONTE_CARLO_BOX`.
    start : int
        Run number of the first corner.

    Returns
    -------
    pandas.DataFrame
        ``run``, ``kind`` ("corner") and one factor column per parameter.
    """
    box = _box(MONTE_CARLO_BOX if box is None else box)
    start = V.integer(start, "start", minimum=0)
    out = pd.DataFrame(list(itertools.product(*box.values())), columns=list(box))
    out.insert(0, "kind", "corner")
    out.insert(0, "run", np.arange(start, start + len(out)))
    return out


def _is_design(obj) -> bool:
    return isinstance(obj, dict) and set(obj) == {1, 2} and all(
        isinstance(v, tuple) and len(v) == 2 for v in obj.values())


def monte_carlo(design, n: int, spread: float | None = None, seed: int = 0, n_jobs: int = 1,
                arm=None, paths_=None, params=("m1", "m2", "l1", "l2"), backend=None,
                box=None, corners: bool = False, **kw) -> pd.DataFrame:
    """Monte-Carlo robustness: the design(s) on ``n`` random arms (and the box's corners).

    The arms come from :func:`random_arms` (``box``; or, with ``spread``, each of ``params``
    in ``[1 − spread, 1 + spread]``) and, with ``corners``, :func:`corner_arms`. Every arm
    tracks every path with the fixed design (the reference from the nominal arm, as in
    :func:`nonlinear_run`). The runs are spread over local cores by joblib (``n_jobs``) in
    tasks of :data:`CHUNK` arms; ``backend`` passes through to ``joblib.Parallel``, so that with
    ``dask.distributed`` installed and a ``Client`` connected, ``backend="dask"`` runs the
    same campaign on a cluster. The rows do not depend on ``n_jobs`` or the backend.

    Parameters
    ----------
    design : dict {1: (controller, prefilter), 2: ...}, or dict name -> such a design
        One design, or several (each meets the same arms; a ``design`` column names them).
    n : int
        Number of random arms (>= 1).
    spread : float, optional
        Relative half-width of each of ``params`` in [0, 1); instead of ``box``.
    seed : int
    n_jobs : int
        joblib workers (1: in this process; -1: every core).
    arm : qftlab.arm.robot.TwoLinkArm, optional
        The nominal arm (default the paper's).
    paths_ : sequence of CartesianPath, optional
        Default the ellipse and the arbitrary path.
    params : sequence of str
        The parameters drawn with ``spread`` (of ``m1, m2, l1, l2, g``).
    backend : str, optional
        joblib backend (default joblib's, loky processes; "dask" for a dask cluster).
    box : dict parameter -> (low, high), optional
        Factor ranges; default :data:`MONTE_CARLO_BOX` (unless ``spread`` is given).
    corners : bool
        Add every corner of the box (runs ``n`` .. ``n + 2^k − 1``, ``kind`` "corner").
    **kw
        Passed to :func:`qftlab.arm.simulate.closed_loop`.

    Returns
    -------
    pandas.DataFrame
        One row per (design, arm, path): ``design`` (with several designs), ``run, kind,
        path``, the factor of each drawn parameter, the metrics
        :data:`qftlab.arm.simulate.RUN_METRICS`, ``worst_joint_err`` (the larger
        ``max_abs_err``: against r, rad) and ``worst_ferr`` (the larger ``max_abs_ferr``:
        against the prefiltered command r_f, rad).
    """
    import joblib  # the process pool; imported when a campaign runs, not with the module

    named = {None: design} if _is_design(design) else design
    if not isinstance(named, dict) or not named:
        raise TypeError("design must be {1: (controller, prefilter), 2: ...} or a dict "
                        "name -> such a design")
    split = {k: _split_design(d) for k, d in named.items()}
    n_jobs = V.integer(n_jobs, "n_jobs")
    if n_jobs == 0 or abs(n_jobs) > 1024:
        raise ValueError(f"n_jobs must be a non-zero worker count (-1: every core), got {n_jobs}")
    if backend is not None:
        V.string(backend, "backend")
    V.instance(corners, (bool, np.bool_), "corners", "True or False")
    if spread is not None:
        spread = V.real(spread, "spread", nonnegative=True)
        if not spread < 1:
            raise ValueError(f"spread must be in [0, 1) (a fraction, e.g. 0.2), got {spread!r}")
        if isinstance(params, (str, bytes)) or not isinstance(params, (list, tuple)):
            raise TypeError(f"params must be a sequence of parameter names, got "
                            f"{type(params).__name__}")
        if not all(isinstance(p, str) for p in params):
            raise TypeError("params must hold parameter names (str) of m1, m2, l1, l2, g")
        if not params or set(params) - {"m1", "m2", "l1", "l2", "g"}:
            raise ValueError(f"params must name some of m1, m2, l1, l2, g; got {params}")
        box = {p: (1.0 - spread, 1.0 + spread) for p in params}
    box = _box(MONTE_CARLO_BOX if box is None else box)
    arms = random_arms(n, seed, box)
    if corners:
        arms = pd.concat([arms, corner_arms(box, start=len(arms))], ignore_index=True)
    arm = TwoLinkArm() if arm is None else V.instance(arm, TwoLinkArm, "arm",
                                                      "a qftlab.arm.robot.TwoLinkArm")
    if paths_ is not None and (isinstance(paths_, (str, bytes))
                               or not isinstance(paths_, (list, tuple)) or not paths_):
        raise TypeError("paths_ must be a non-empty sequence of CartesianPath")
    paths_ = [ellipse_path(), arbitrary_path()] if paths_ is None else list(paths_)
    trajs = [cartesian_to_joint(arm, p) for p in paths_]
    base = {k: getattr(arm, k) for k in ("m1", "m2", "l1", "l2", "g")}
    plants = [{**base, **{p: base[p] * float(f) for p, f in zip(box, row, strict=True)}}
              for row in arms[list(box)].to_numpy()]
    chunks = [range(i, min(i + CHUNK, len(plants))) for i in range(0, len(plants), CHUNK)]
    jobs = [(name, traj, c) for name in named for traj in trajs for c in chunks]
    tasks = (joblib.delayed(run_batch)(*split[name], traj, [plants[i] for i in c], kw)
             for name, traj, c in jobs)
    if backend is None:
        results = joblib.Parallel(n_jobs=n_jobs)(tasks)
    else:  # parallel_config registers the external backends (dask) on first use
        with joblib.parallel_config(backend=backend, n_jobs=n_jobs):
            results = joblib.Parallel()(tasks)
    rows = []
    for (name, traj, c), res in zip(jobs, results, strict=True):
        for i, metrics in zip(c, res, strict=True):
            rows.append({**({} if name is None else {"design": name}),
                         "run": int(arms["run"].iat[i]), "kind": arms["kind"].iat[i],
                         "path": traj.name, **arms.iloc[i][list(box)].astype(float).to_dict(),
                         **metrics})
    out = pd.DataFrame(rows)
    out["worst_joint_err"] = out[["max_abs_err_q1", "max_abs_err_q2"]].max(axis=1)
    out["worst_ferr"] = out[["max_abs_ferr_q1", "max_abs_ferr_q2"]].max(axis=1)
    return out


def campaign(designs, n: int = 1000, seed: int = 2026, n_jobs: int = -1, backend=None,
             box=None, **kw):
    """The Monte-Carlo campaign of notebook 07: ``n`` random arms and every corner of the
    box, every design, the ellipse and the arbitrary path.

    Parameters
    ----------
    designs : dict name -> design
        E.g. :func:`campaign_designs`.
    n, seed, n_jobs, backend, box
        As for :func:`monte_carlo` (default 1000 arms, seed 2026, every core).
    **kw
        Passed to :func:`qftlab.arm.simulate.closed_loop`.

    Returns
    -------
    table : pandas.DataFrame
        The :func:`monte_carlo` rows.
    meta : dict
        ``seed, n, n_corners, box, paths, designs, step_s, qftlab_version, runs, n_jobs,
        backend`` and ``design_coefficients`` (:func:`design_record` of each design, which
        :func:`read_campaign` checks). No wall time: the file's bytes depend only on the
        computation (``python -m qftlab.arm.nonlinear --full`` prints the time).
    """
    if not isinstance(designs, dict) or not designs or _is_design(designs):
        raise TypeError("designs must be a dict name -> design, e.g. campaign_designs()")
    for name, d in designs.items():
        _split_design(d, f"designs[{name!r}]")
    box = _box(MONTE_CARLO_BOX if box is None else box)
    table = monte_carlo(designs, n, seed=seed, n_jobs=n_jobs, backend=backend, box=box,
                        corners=True, **kw)
    meta = {"seed": int(seed), "n": int(n), "n_corners": 2 ** len(box),
            "box": {k: list(v) for k, v in box.items()},
            "distribution": "each factor uniform in its box range, independent; link "
                            "inertias m l^2/12 follow; no friction",
            "paths": sorted(set(table["path"])), "designs": list(designs),
            "step_s": float(kw.get("step", DEFAULT_STEP)), "qftlab_version": __version__,
            "runs": int(len(table)), "n_jobs": int(n_jobs), "backend": backend or "loky",
            "design_coefficients": {name: design_record(d) for name, d in designs.items()}}
    return table, meta


def design_record(design) -> dict:
    """The transfer-function coefficients of a two-joint design, as a campaign records them.

    Parameters
    ----------
    design : dict joint -> (controller, prefilter)
        As :func:`qftlab.design.read_design` returns.

    Returns
    -------
    dict
        ``{"1": {"controller": [num, den], "prefilter": [num, den]}, "2": ...}``, each
        polynomial highest power first, scaled so that the denominator's leading
        coefficient is 1, at 10 significant digits.
    """
    controllers, prefilters = _split_design(design)

    def coefficients(obj):
        tf = obj.tf()
        num, den = (np.asarray(c, float).ravel() for c in (tf.num[0][0], tf.den[0][0]))
        return [[float(f"{v:.10g}") for v in c / den[0]] for c in (num, den)]

    return {str(j): {"controller": coefficients(controllers[j]),
                     "prefilter": coefficients(prefilters[j])} for j in (1, 2)}


def campaign_designs() -> dict:
    """The two designs of the workbook: ``{"paper": ..., "workbook": ...}`` — the paper's
    G1, G2, F1, F2 (``data/paper.json``) and the workbook's ``data/design.json``."""
    published = paper.load()
    return {"paper": {j: (published.controllers[j], Prefilter(*published.prefilters[j]))
                      for j in (1, 2)},
            "workbook": read_design(io.read_json("design.json"))}


def read_campaign(designs=None):
    """The committed campaign: ``(table, meta)`` from ``data/monte_carlo.csv`` and
    ``data/monte_carlo_meta.json``.

    Parameters
    ----------
    designs : dict name -> design, optional
        The designs the campaign is read for (e.g. :func:`campaign_designs`). Each must equal
        the design the campaign ran, coefficient by coefficient to
        :data:`CAMPAIGN_DESIGN_RTOL`; otherwise the committed result belongs to another
        design and a ``ValueError`` says to re-run it.
    """
    table, meta = io.read_csv(CAMPAIGN_FILE), io.read_json(CAMPAIGN_META)
    if designs is None:
        return table, meta
    if not isinstance(designs, dict) or not designs or _is_design(designs):
        raise TypeError("designs must be a dict name -> design, e.g. campaign_designs()")
    rerun = ("re-run it: python -m qftlab.arm.nonlinear --full, or notebook 07 with "
             "QFTLAB_MONTE_CARLO=1")
    recorded = meta.get("design_coefficients")
    if not isinstance(recorded, dict):
        raise ValueError(f"{CAMPAIGN_META} records no design coefficients, so the committed "
                         f"campaign cannot be checked against the designs; {rerun}")
    for name, d in designs.items():
        if name not in recorded:
            raise ValueError(f"the committed campaign ran no design {name!r} (it ran "
                             f"{sorted(recorded)}); {rerun}")
        now = design_record(d)
        for joint, parts in now.items():
            for part, polys in parts.items():
                then = recorded[name].get(joint, {}).get(part)
                same = then is not None and len(then) == 2 and all(
                    len(a) == len(b) and np.allclose(a, b, rtol=CAMPAIGN_DESIGN_RTOL, atol=0)
                    for a, b in zip(polys, then, strict=True))
                if not same:
                    raise ValueError(
                        f"the committed campaign ran another {name!r} design: joint {joint}'s "
                        f"{part} was {then}, is {polys}; {rerun}")
    return table, meta


def _targets(targets):
    """Error levels per path (rad), checked; default :data:`ERROR_TARGETS`."""
    if targets is None:
        return dict(ERROR_TARGETS)
    targets = V.mapping(targets, "targets", "a dict path -> rad")
    return {p: V.real(v, f"targets[{p!r}]", positive=True, unit="(rad)")
            for p, v in targets.items()}


def _wilson(k, n, z=1.96):
    """95 % Wilson interval of a fraction ``k/n``."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def campaign_summary(table: pd.DataFrame, targets=None, quantiles=(0.5, 0.95, 0.99)):
    """Per design and path: quantiles of the worst joint errors and peak torques over the
    random arms, the fraction meeting the error target, and the worst arm.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`monte_carlo` rows with ``design`` and ``kind`` columns.
    targets : dict path -> rad, optional
        Error levels; default :data:`ERROR_TARGETS`.
    quantiles : sequence of float
        Quantiles in (0, 1) of the random arms.

    Returns
    -------
    pandas.DataFrame
        Index ``(design, path)``; columns ``n_random``, ``target_rad``, ``worst_ferr_qXX`` and
        ``worst_err_qXX`` (rad, against r_f and against r), ``tau1_qXX``, ``tau2_qXX`` (peak
        |torque|, N·m), their maxima over every arm (corners included), ``meets_rf`` and
        ``meets_r`` (fractions of the random arms within the target, with 95 % Wilson
        bounds ``_lo``/``_hi``), and the worst arm (largest ``worst_ferr``): ``worst_run``,
        ``worst_kind`` and its factors ``worst_<param>``.
    """
    need = {"design", "path", "kind", "run", "worst_ferr", "worst_joint_err", "max_abs_tau1",
            "max_abs_tau2"}
    if not isinstance(table, pd.DataFrame) or not need <= set(table.columns):
        raise ValueError(f"table must be monte_carlo rows with the columns {sorted(need)}")
    targets = _targets(targets)
    q = V.real_array(quantiles, "quantiles", ndim=1, what="quantiles in (0, 1)")
    if np.any((q <= 0) | (q >= 1)):
        raise ValueError(f"quantiles must lie in (0, 1), got {quantiles!r}")
    factors = [c for c in ("m1", "m2", "l1", "l2", "g") if c in table.columns]
    metrics = {"worst_ferr": "worst_ferr", "worst_err": "worst_joint_err",
               "tau1": "max_abs_tau1", "tau2": "max_abs_tau2"}
    rows = {}
    for (d, p), g in table.groupby(["design", "path"], sort=False):
        rnd = g[g["kind"] == "random"]
        row = {"n_random": len(rnd), "target_rad": float(targets.get(p, math.nan))}
        for label, col in metrics.items():
            for qq in q:
                row[f"{label}_q{round(100 * qq):02d}"] = float(rnd[col].quantile(qq))
            row[f"{label}_max"] = float(g[col].max())
        for label, col in (("meets_rf", "worst_ferr"), ("meets_r", "worst_joint_err")):
            k = int((rnd[col] <= row["target_rad"]).sum())
            row[label] = k / len(rnd) if len(rnd) else math.nan
            row[f"{label}_lo"], row[f"{label}_hi"] = _wilson(k, len(rnd))
        worst = g.loc[g["worst_ferr"].idxmax()]
        row["worst_run"], row["worst_kind"] = int(worst["run"]), worst["kind"]
        row.update({f"worst_{f}": float(worst[f]) for f in factors})
        rows[(d, p)] = row
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.names = ["design", "path"]
    return out


def convergence(table: pd.DataFrame, column: str = "worst_ferr", targets=None,
                ns=None) -> pd.DataFrame:
    """Campaign estimates against the number of random arms used (the first ``n`` arms).

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`monte_carlo` rows with ``design`` and ``kind`` columns.
    column : str
        The metric (default the worst error against r_f, rad).
    targets : dict path -> rad, optional
        Default :data:`ERROR_TARGETS`.
    ns : sequence of int, optional
        Numbers of arms; default 20 values from 10 to all, spaced logarithmically.

    Returns
    -------
    pandas.DataFrame
        ``design, path, n, median, q95`` (of ``column``), ``meets`` (the fraction within
        the target) and its 95 % Wilson bounds ``meets_lo, meets_hi``.
    """
    V.string(column, "column")
    if not isinstance(table, pd.DataFrame) or not {"design", "path", "kind", "run",
                                                   column} <= set(table.columns):
        raise ValueError(f"table must be monte_carlo rows with design, path, kind, run and "
                         f"the column {column!r}")
    targets = _targets(targets)
    rows = []
    for (d, p), g in table[table["kind"] == "random"].groupby(["design", "path"], sort=False):
        v = g.sort_values("run")[column].to_numpy()
        grid = (np.unique(np.geomspace(min(10, v.size), v.size, 20).astype(int)) if ns is None
                else V.real_array(ns, "ns", ndim=1, what="numbers of arms").astype(int))
        for k in grid:
            if not 1 <= k <= v.size:
                raise ValueError(f"ns must lie in 1..{v.size}, got {k}")
            head = v[:k]
            hits = int(np.sum(head <= targets.get(p, math.nan)))
            lo, hi = _wilson(hits, int(k))
            rows.append({"design": d, "path": p, "n": int(k), "median": float(np.median(head)),
                         "q95": float(np.quantile(head, 0.95)), "meets": hits / int(k),
                         "meets_lo": lo, "meets_hi": hi})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    """``python -m qftlab.arm.nonlinear [--full] [--n N] [--seed S] [--jobs J]``: with
    ``--full``, re-run the campaign on both designs and write ``data/monte_carlo.csv`` and
    ``data/monte_carlo_meta.json``; without it, print the committed campaign's summary."""
    parser = argparse.ArgumentParser(prog="python -m qftlab.arm.nonlinear",
                                     description="The Monte-Carlo campaign of notebook 07.")
    parser.add_argument("--full", action="store_true",
                        help="re-run the campaign and write data/monte_carlo.csv (minutes)")
    parser.add_argument("--n", type=int, default=1000, help="random arms (default 1000)")
    parser.add_argument("--seed", type=int, default=2026, help="seed (default 2026)")
    parser.add_argument("--jobs", type=int, default=-1, help="joblib workers (default all)")
    args = parser.parse_args(argv)
    if args.full:
        start = time.perf_counter()
        table, meta = campaign(campaign_designs(), n=args.n, seed=args.seed, n_jobs=args.jobs)
        wall = time.perf_counter() - start
        io.write_csv(table, CAMPAIGN_FILE, significant=CAMPAIGN_DIGITS)
        io.write_json(meta, CAMPAIGN_META)
        print(f"{meta['runs']} runs in {wall:.1f} s ({meta['runs'] / wall:.1f} runs per "
              f"second on n_jobs={args.jobs}); wrote {CAMPAIGN_FILE} and {CAMPAIGN_META}")
    else:
        table, meta = read_campaign(campaign_designs())
        print(f"committed campaign: n={meta['n']}, seed={meta['seed']}, {meta['runs']} runs "
              "on the current designs; --full re-runs it")
    with pd.option_context("display.width", 160, "display.max_columns", 40):
        print(campaign_summary(table).T.to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())

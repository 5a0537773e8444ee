"""The arm's linearisation (notebook 02): records, a 2 × 2 fit per motion, the family.

The identification motions of :mod:`qftlab.arm.paths` are turned into input/output records
by the arm's inverse dynamics (:func:`torque_record`), each record is fitted with the 2 × 2
integrator-lag model of :mod:`qftlab.arm.identify` and its equivalent diagonal plants
(:func:`identify_trajectories`), the fits are gated by their quality (:func:`gate_fits`) and
joined into an interval family (:func:`interval_hull`), which is compared with the paper's
(:func:`compare_intervals`, :func:`box_centre_model`). :func:`gravity_stiffness`,
:func:`pendulum_frequencies` and :func:`inertia_gain_ranges` give the physics the fits are
read against. Angles are in rad, torques in N·m, frequencies in rad/s.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import _validate as V
from .identify import (
    ELEMENTS,
    MimoIntegratorLag,
    equivalent_diagonal_fit,
    fit_mimo_integrator_lag,
    fit_percent,
)
from .records import default_frequencies

__all__ = [
    "MAX_MODE_GROWTH",
    "box_centre_model",
    "compare_intervals",
    "gate_fits",
    "gravity_stiffness",
    "identify_trajectories",
    "inertia_gain_ranges",
    "interval_hull",
    "pendulum_frequencies",
    "torque_record",
    "validation_table",
]


def interval_hull(fits):
    """Interval hull of per-record fits.

    Parameters
    ----------
    fits : pandas.DataFrame
        Columns ``element, a, b`` (one row per record and element).

    Returns
    -------
    pandas.DataFrame
        Columns ``element, a_min, a_max, b_min, b_max, n_fits``, elements in order of first
        appearance.
    """
    V.instance(fits, pd.DataFrame, "fits", "a pandas.DataFrame of fits")
    missing = {"element", "a", "b"} - set(fits.columns)
    if missing:
        raise ValueError(f"fits lacks column(s) {sorted(missing)}")
    g = fits.groupby("element", sort=False)
    hull = pd.DataFrame(
        {
            "a_min": g["a"].min(),
            "a_max": g["a"].max(),
            "b_min": g["b"].min(),
            "b_max": g["b"].max(),
            "n_fits": g["a"].size(),
        }
    ).reset_index()
    return hull[["element", "a_min", "a_max", "b_min", "b_max", "n_fits"]]


#: Largest :func:`mode_growth` of an accepted fit: above it round-off in the record is
#: amplified by more than a thousandfold in the fitted poles and gains.
MAX_MODE_GROWTH = 1e3


def gate_fits(fits, min_fit, max_growth=MAX_MODE_GROWTH):
    """Mark the per-record fits that are good enough, and well enough posed, for the hull.

    Parameters
    ----------
    fits : pandas.DataFrame
        From :func:`identify_trajectories` (columns ``trajectory, element, a, b,
        fit_percent`` and, when present, ``mode_growth, converged``; elements P11, P12, P21,
        P22 and optionally q11, q22).
    min_fit : float
        Threshold in percent on the time-domain fit of an output.  ``P_ij`` is accepted when
        the fit of its output ``q_i`` reaches it; ``q_ii`` (built from all four elements of
        the record's 2 × 2 model) when all four are accepted.  The fit percent of a ``q_ii``
        row itself, the agreement of ``a/(s(s+b))`` with ``1/[P^-1]_ii``, says nothing about
        the data and is not gated.
    max_growth : float
        Largest accepted ``mode_growth`` (:func:`mode_growth`): a row whose unstable pole
        grows by more than this over the record is ill-conditioned (its parameters follow
        the round-off of the record) and is rejected, as is a row whose refinement did not
        converge.  Both tests apply only when ``fits`` has these columns.

    Returns
    -------
    pandas.DataFrame
        A copy of ``fits`` with three columns added: ``fit_of`` (what the row's fit percent
        measures: ``"output q1 (time)"`` / ``"output q2 (time)"`` for P elements,
        ``"1/[P^-1]_ii (response)"`` for q elements), ``accepted`` (bool) and ``reason``
        (why a row is rejected; empty when accepted).

    Raises
    ------
    ValueError
        If a column is missing, ``min_fit`` or ``max_growth`` is not a valid number, or a
        record has q rows without its four P rows.
    """
    if not isinstance(fits, pd.DataFrame):
        raise TypeError(f"fits must be a pandas DataFrame (from identify_trajectories), got "
                        f"{type(fits).__name__}")
    missing = {"trajectory", "element", "fit_percent"} - set(fits.columns)
    if missing:
        raise ValueError(f"fits lacks column(s) {sorted(missing)}")
    min_fit = V.real(min_fit, "min_fit", unit="(percent)")
    max_growth = V.real(max_growth, "max_growth", allow_inf=True)
    if max_growth < 1:
        raise ValueError(f"max_growth must be >= 1 (a growth factor), got {max_growth!r}")
    out = fits.copy()
    element = out["element"].astype(str)
    is_p = element.isin([name for name, _, _ in ELEMENTS])
    is_q = element.isin(["q11", "q22"])
    output = element.str[1].where(is_p)
    out["fit_of"] = np.where(is_p, "output q" + output.fillna("") + " (time)",
                             np.where(is_q, "1/[P^-1]_ii (response)", ""))
    p_rows = out[is_p]
    counts = p_rows.groupby("trajectory").element.nunique()
    q_traj = out.loc[is_q, "trajectory"]
    lacking = sorted(set(q_traj) - set(counts[counts == 4].index))
    if lacking:
        raise ValueError(f"records {lacking} have q rows but not all of P11, P12, P21, P22; "
                         "pass the fits of identify_trajectories unchanged")
    reason = pd.Series("", index=out.index, dtype=object)
    low = is_p & (out["fit_percent"] < min_fit)
    reason[low] = [f"fit {f:.1f} % < {min_fit:g} %" for f in out.loc[low, "fit_percent"]]
    if "mode_growth" in out.columns:
        grows = is_p & (out["mode_growth"] > max_growth) & (reason == "")
        reason[grows] = [f"unstable mode grows x{g:.2g} over the record (> {max_growth:g}): "
                         "ill-conditioned" for g in out.loc[grows, "mode_growth"]]
    if "converged" in out.columns:
        stuck = is_p & ~out["converged"].astype(bool) & (reason == "")
        reason[stuck] = "refinement not converged"
    rejected_p = out[is_p & (reason != "")].groupby("trajectory").element.apply(list)
    for k in np.flatnonzero(is_q.to_numpy()):
        names = rejected_p.get(out["trajectory"].iloc[k])
        if names:
            reason.iloc[k] = f"built from rejected {', '.join(names)}"
    out["accepted"] = (reason == "").astype(bool)
    out["reason"] = reason
    return out


def _check_arm(arm, attrs):
    if not all(callable(getattr(arm, a, None)) for a in attrs):
        raise TypeError(f"arm must be a qftlab.arm.robot.TwoLinkArm (with {', '.join(attrs)}), "
                        f"got {type(arm).__name__}")


def gravity_stiffness(arm, q, step=1e-5):
    """Gradient ``K(q) = dG/dq`` of the gravity torques: the arm's posture-dependent spring.

    Near a posture ``q0`` the gravity torque is ``G(q0) + K(q0) (q - q0)``, so the
    linearised arm is ``M(q0) dq'' + K(q0) dq = dtau``: a load ``G(q0)`` plus a spring.
    ``K`` is the Hessian of the potential energy, symmetric; positive definite where the
    arm hangs (a stable pendulum), indefinite or negative where it points up.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        Anything with a vectorised ``gravity(q)`` in N·m.
    q : array_like, shape (..., 2)
        Joint angles in rad.
    step : float
        Central-difference step in rad (the error is of order ``step**2`` relative).

    Returns
    -------
    ndarray, shape (..., 2, 2)
        ``K[..., i, j] = dG_i/dq_j`` in N·m/rad.

    Raises
    ------
    ValueError
        If ``q`` is not finite with a last axis of length 2, or ``step`` is out of range.
    """
    _check_arm(arm, ("gravity",))
    q = V.as_array(q, "q", float, "joint angles in rad, shape (..., 2)")
    if q.shape[-1:] != (2,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be finite with last axis of length 2, got shape {q.shape}")
    step = V.real(step, "step", unit="(rad)")
    if not 0 < step < 1e-2:
        raise ValueError(f"step must be a number in (0, 0.01) rad, got {step!r}")
    cols = []
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = step
        cols.append((arm.gravity(q + dq) - arm.gravity(q - dq)) / (2 * step))
    return np.stack(cols, axis=-1)


def pendulum_frequencies(arm, q):
    """Frequencies of the arm's small free swings about postures ``q`` (no torque).

    The roots of ``det(K(q) - w^2 M(q)) = 0`` with ``K`` from :func:`gravity_stiffness`.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        Supplies ``mass_matrix`` and ``gravity``.
    q : array_like, shape (..., 2)
        Joint angles in rad.

    Returns
    -------
    ndarray, shape (..., 2)
        Per posture, ascending, ``sign(lam) sqrt(|lam|)`` in rad/s of the two eigenvalues
        ``lam`` of ``M^-1 K``: a positive entry is the frequency of a pendulum mode, a
        negative one the divergence rate of a mode that falls (an inverted pendulum).

    Raises
    ------
    ValueError
        As :func:`gravity_stiffness`.
    """
    _check_arm(arm, ("mass_matrix", "gravity"))
    K = gravity_stiffness(arm, q)
    M = arm.mass_matrix(q)
    L = np.linalg.cholesky(M)
    Linv = np.linalg.inv(L)
    S = Linv @ (0.5 * (K + np.swapaxes(K, -1, -2))) @ np.swapaxes(Linv, -1, -2)
    lam = np.linalg.eigvalsh(S)
    return np.sign(lam) * np.sqrt(np.abs(lam))


def inertia_gain_ranges(arm, q):
    """High-frequency gains of the arm's plant elements over a set of postures.

    Above the pendulum frequencies (:func:`pendulum_frequencies`) and the identification
    band the gravity-compensated arm at a posture ``q`` is ``M(q)^-1 / s^2``, so the gain
    ``a`` of ``P_ij`` tends to ``[M(q)^-1]_ij`` and that of ``q_ii = 1/[P^-1]_ii`` to
    ``1 / M_ii(q)``.  Their ranges over the postures set the height of the high-frequency
    templates that the physics asks for.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        Supplies ``mass_matrix``.
    q : array_like, shape (N, 2)
        Postures in rad (e.g. all samples of a set of motions).

    Returns
    -------
    pandas.DataFrame
        Index ``P11, P12, P21, P22, q11, q22``; columns ``a_min, a_max`` (rad/(N·m·s²)) and
        ``height_db = 20 log10(max |a| / min |a|)``, the height of a template of
        ``a/s^2`` over these gains (infinite if ``a`` changes sign).
    """
    _check_arm(arm, ("mass_matrix",))
    q = V.as_array(q, "q", float, "postures in rad, shape (N, 2)")
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 1 or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be a finite (N, 2) array of postures, got shape {q.shape}")
    M = arm.mass_matrix(q)
    Minv = np.linalg.inv(M)
    gains = {name: Minv[:, i, j] for name, i, j in ELEMENTS}
    gains["q11"], gains["q22"] = 1.0 / M[:, 0, 0], 1.0 / M[:, 1, 1]
    rows = {}
    for name, a in gains.items():
        lo, hi = float(a.min()), float(a.max())
        same_sign = lo * hi > 0
        height = 20 * np.log10(np.abs(a).max() / np.abs(a).min()) if same_sign else np.inf
        rows[name] = (lo, hi, float(height))
    return pd.DataFrame.from_dict(rows, orient="index", columns=["a_min", "a_max", "height_db"])


# ----------------------------------------------------------------------------- arm records
def torque_record(arm, trajectory, gravity="compensate"):
    """Input/output record of a joint trajectory: the required torques and the joint angles.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        Supplies ``inverse_dynamics`` and ``gravity``.
    trajectory : qftlab.arm.paths.Trajectory
        Joint motion (t, q, qd, qdd).
    gravity : {"compensate", "include"}
        ``"compensate"``: the input is ``tau - G(q)``, the torque beyond the static gravity
        torque (what an LTI ``a/(s(s+b))`` element can represent: zero at rest).
        ``"include"``: the full required torque.

    Returns
    -------
    t : ndarray, shape (N,)
    u : ndarray, shape (N, 2)
        Input torques in N·m.
    y : ndarray, shape (N, 2)
        Joint angles in rad.
    """
    V.choice(gravity, "gravity", ("compensate", "include"))
    for label, obj, attrs in (("arm", arm, ("inverse_dynamics", "gravity")),
                              ("trajectory", trajectory, ("t", "q", "qd", "qdd"))):
        if not all(hasattr(obj, a) for a in attrs):
            raise TypeError(f"{label} must have {', '.join(attrs)} (a qftlab.arm.robot.TwoLinkArm, "
                            f"a qftlab.arm.paths.Trajectory), got {type(obj).__name__}")
    tau = arm.inverse_dynamics(trajectory.q, trajectory.qd, trajectory.qdd)
    if gravity == "compensate":
        tau = tau - arm.gravity(trajectory.q)
    return trajectory.t, tau, trajectory.q


def identify_trajectories(arm, trajectories, gravity="compensate", start="rest",
                          max_condition=30.0):
    """2 × 2 fit and equivalent diagonal plants for each trajectory.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
    trajectories : sequence of qftlab.arm.paths.Trajectory
    gravity : {"compensate", "include"}
        See :func:`torque_record`.
    start : {"free", "rest"}
        See :func:`fit_integrator_lag`; the trajectories start at rest, so ``"rest"``.
    max_condition : float
        See :func:`fit_mimo_integrator_lag`.

    Returns
    -------
    fits : pandas.DataFrame
        Columns ``trajectory, element, a, b, fit_percent, mode_growth, converged``; elements
        P11, P12, P21, P22, q11, q22.  For ``P_ij`` the fit percent is that of output i,
        simulated by the 2 × 2 model from the torques of the record, against the trajectory
        (the nonlinear arm's output).  For ``q_ii`` it is :func:`response_fit_percent` of
        the ``a/(s(s+b))`` approximation against ``1/[P^-1]_ii`` of that record's 2 × 2 model
        over the fitting band.  ``mode_growth`` and ``converged`` are those of the fitted
        output row (:attr:`~qftlab.arm.identify.MimoIntegratorLag.diagnostics`; for ``q_ii``
        the worse of the two rows).
    models : dict
        Trajectory name -> :class:`MimoIntegratorLag`.
    """
    if isinstance(trajectories, (str, bytes)) or not isinstance(trajectories, (list, tuple)):
        raise TypeError("trajectories must be a sequence of qftlab.arm.paths.Trajectory, got "
                        f"{type(trajectories).__name__}")
    V.choice(start, "start", ("free", "rest"))
    max_condition = V.real(max_condition, "max_condition", positive=True, allow_inf=True)
    for k, tr in enumerate(trajectories):
        if not all(hasattr(tr, a) for a in ("name", "t", "q", "qd", "qdd")):
            raise TypeError(f"trajectories[{k}] must be a qftlab.arm.paths.Trajectory, got "
                            f"{type(tr).__name__}")
    rows = []
    models = {}
    for tr in trajectories:
        t, u, y = torque_record(arm, tr, gravity)
        w = default_frequencies(t, u)
        model = fit_mimo_integrator_lag(t, u, y, freqs=w, max_condition=max_condition,
                                        start=start)
        models[tr.name] = model
        y_hat = model.simulate(t, u, y[0])
        fp = [fit_percent(y[:, i], y_hat[:, i]) for i in range(2)]
        growth = model.diagnostics["mode_growth"]
        converged = model.diagnostics["converged"]
        for name, i, j in ELEMENTS:
            rows.append((tr.name, name, model.a[i, j], model.b[i, j], fp[i], growth[i],
                         converged[i]))
        for name, (a, b, fit) in equivalent_diagonal_fit(model, w).items():
            # q_ii is built from both rows of the record's model
            rows.append((tr.name, name, a, b, fit, growth.max(), converged.all()))
    fits = pd.DataFrame(rows, columns=["trajectory", "element", "a", "b", "fit_percent",
                                       "mode_growth", "converged"])
    return fits, models


def validation_table(arm, models, trajectory, gravity="compensate"):
    """Fit percent of every model on a record it was not fitted to.

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
    models : dict
        Name -> :class:`MimoIntegratorLag` (e.g. from :func:`identify_trajectories`).
    trajectory : qftlab.arm.paths.Trajectory
        The validation motion.
    gravity : {"compensate", "include"}
        Must match the identification.

    Returns
    -------
    pandas.DataFrame
        Columns ``model, fit_q1, fit_q2`` (percent, outputs simulated from the validation
        torques starting at rest at the trajectory's initial angles).
    """
    V.mapping(models, "models", "a mapping name -> MimoIntegratorLag")
    for name, model in models.items():
        V.instance(model, MimoIntegratorLag, f"models[{name!r}]", "a MimoIntegratorLag")
    t, u, y = torque_record(arm, trajectory, gravity)
    rows = []
    for name, model in models.items():
        y_hat = model.simulate(t, u, y[0])
        rows.append((name, fit_percent(y[:, 0], y_hat[:, 0]), fit_percent(y[:, 1], y_hat[:, 1])))
    return pd.DataFrame(rows, columns=["model", "fit_q1", "fit_q2"])


def compare_intervals(hull, published):
    """Identified intervals beside published ones.

    Parameters
    ----------
    hull : pandas.DataFrame
        From :func:`interval_hull`.
    published : dict
        Element name -> object with ``a=(lo, hi)`` and ``b=(lo, hi)`` (e.g.
        ``qftlab.paper.load().elements``); elements missing there get NaN.

    Returns
    -------
    pandas.DataFrame
        Columns ``element, a_paper_lo, a_paper_hi, a_lo, a_hi, b_paper_lo, b_paper_hi, b_lo,
        b_hi``.
    """
    V.instance(hull, pd.DataFrame, "hull", "an interval_hull DataFrame")
    V.mapping(published, "published", "a mapping element name -> ElementInterval")
    need = {"element", "a_min", "a_max", "b_min", "b_max"}
    if not need <= set(hull.columns):
        raise ValueError(f"hull needs the columns {sorted(need)} (see interval_hull), has "
                         f"{list(hull.columns)}")
    rows = []
    for r in hull.itertuples(index=False):
        pub = published.get(r.element)
        pa = pub.a if pub is not None else (np.nan, np.nan)
        pb = pub.b if pub is not None else (np.nan, np.nan)
        rows.append((r.element, pa[0], pa[1], r.a_min, r.a_max, pb[0], pb[1], r.b_min, r.b_max))
    return pd.DataFrame(rows, columns=["element", "a_paper_lo", "a_paper_hi", "a_lo", "a_hi",
                                       "b_paper_lo", "b_paper_hi", "b_lo", "b_hi"])


# ----------------------------------------------------------------------------- the 2 × 2 model
def box_centre_model(elements):
    """The 2 × 2 plant at the centre of published parameter intervals.

    Parameters
    ----------
    elements : dict
        ``"P11", "P12", "P21", "P22"`` -> object with ``a=(lo, hi)`` and ``b=(lo, hi)``
        (e.g. ``qftlab.paper.load().elements``).

    Returns
    -------
    MimoIntegratorLag
        ``a_ij`` and ``b_ij`` the midpoints of the intervals.

    Raises
    ------
    ValueError
        If an element is missing.
    """
    V.mapping(elements, "elements", "a mapping P11, P12, P21, P22 -> ElementInterval")
    missing = [name for name, _, _ in ELEMENTS if name not in elements]
    if missing:
        raise ValueError(f"elements lacks {missing}; pass intervals for P11, P12, P21, P22")
    a = np.empty((2, 2))
    b = np.empty((2, 2))
    for name, i, j in ELEMENTS:
        try:
            a[i, j] = 0.5 * (float(elements[name].a[0]) + float(elements[name].a[1]))
            b[i, j] = 0.5 * (float(elements[name].b[0]) + float(elements[name].b[1]))
        except (AttributeError, IndexError, TypeError, ValueError) as exc:
            raise TypeError(f"elements[{name!r}] must have intervals a=(lo, hi) and "
                            f"b=(lo, hi) (an ElementInterval): {exc}") from None
    return MimoIntegratorLag(a=a, b=b)

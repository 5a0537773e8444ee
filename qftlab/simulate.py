"""Nonlinear simulation of the arm under a torque law.

High-gain PID loops make the closed-loop arm stiff, so the default integrator is the implicit
Radau method of ``scipy.integrate.solve_ivp``. A failed or diverging integration raises
``SimulationError``; it never returns quiet NaNs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from . import _validate as V
from .robot import TwoLinkArm

__all__ = ["SimulationError", "simulate", "zero_torque"]

COLUMNS = ["t", "q1", "q2", "qd1", "qd2", "tau1", "tau2"]


class SimulationError(RuntimeError):
    """The integration failed, produced non-finite values or diverged."""


def zero_torque(t, q, qd) -> np.ndarray:
    """The open-loop, unactuated arm: tau = 0."""
    return np.zeros(2)


def simulate(
    arm: TwoLinkArm,
    torque_law: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
    t_span: tuple[float, float],
    q0,
    qd0=(0.0, 0.0),
    t_eval=None,
    method: str = "Radau",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_speed: float = 1e3,
    max_step: float = np.inf,
) -> pd.DataFrame:
    """Integrate M q'' + C q' + G = tau(t, q, q') from rest or any initial state.

    Parameters
    ----------
    arm : TwoLinkArm
        The arm (possibly ``arm.scaled(...)`` for model-error studies).
    torque_law : callable
        ``tau = torque_law(t, q, qd)`` returning two joint torques in N·m.
    t_span : (float, float)
        Start and end time in s, end > start.
    q0, qd0 : array_like, shape (2,)
        Initial joint angles (rad) and rates (rad/s).
    t_eval : array_like, optional
        Output times in s (increasing, inside ``t_span``); default 1 ms spacing.
    method : str
        ``solve_ivp`` method; "Radau" (default) or "BDF" for stiff loops, "DOP853"/"RK45"
        for the open-loop arm.
    rtol, atol : float
        Integration tolerances.
    max_speed : float
        A joint rate above this (rad/s) is taken as divergence and raises ``SimulationError``.
    max_step : float
        Largest integrator step in s.

    Returns
    -------
    pandas.DataFrame
        Columns ``t, q1, q2, qd1, qd2, tau1, tau2`` at ``t_eval``.

    Raises
    ------
    SimulationError
        If the integrator fails, a value is non-finite, or a joint rate exceeds ``max_speed``.
    """
    if not isinstance(arm, TwoLinkArm):
        raise TypeError(f"arm must be a TwoLinkArm, got {type(arm).__name__}")
    if not callable(torque_law):
        raise TypeError("torque_law must be callable as torque_law(t, q, qd) -> tau")
    span = V.real_array(t_span, "t_span", what="(start, end) times in s", allow_nan=True,
                        allow_inf=True)
    if span.shape != (2,):
        raise ValueError(f"t_span must be (start, end) in s, got shape {span.shape}")
    t0, t1 = (float(v) for v in span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t_span must be (start, end) with end > start, got {t_span!r}")
    q0 = V.real_array(q0, "q0", what="two joint angles in rad", allow_nan=True,
                      allow_inf=True, nonempty=False).reshape(-1)
    qd0 = V.real_array(qd0, "qd0", what="two joint rates in rad/s", allow_nan=True,
                       allow_inf=True, nonempty=False).reshape(-1)
    if q0.shape != (2,) or qd0.shape != (2,) or not np.all(np.isfinite(np.r_[q0, qd0])):
        raise ValueError("q0 and qd0 must be two finite numbers each (joint 1, joint 2)")
    V.string(method, "method")
    rtol = V.real(rtol, "rtol", positive=True)
    atol = V.real(atol, "atol", positive=True)
    max_speed = V.real(max_speed, "max_speed", positive=True, unit="(rad/s)")
    max_step = V.real(max_step, "max_step", positive=True, allow_inf=True, unit="(s)")
    if t_eval is None:
        if (t1 - t0) / 1e-3 > 1e7:
            raise ValueError(
                f"t_span {t_span!r} gives more than 1e7 output samples at 1 ms; give t_eval"
            )
        n = int(round((t1 - t0) / 1e-3)) + 1
        t_eval = np.linspace(t0, t1, n)
    t_eval = V.real_array(t_eval, "t_eval", what="output times in s")
    if t_eval.ndim != 1 or np.any(np.diff(t_eval) <= 0) or t_eval[0] < t0 or t_eval[-1] > t1:
        raise ValueError("t_eval must be strictly increasing times inside t_span")

    def torque(t, q, qd):
        tau = np.asarray(torque_law(t, q, qd))
        if tau.dtype.kind not in "biuf":
            raise TypeError(f"torque_law must return two real torques, got {tau.dtype} values")
        tau = tau.astype(float).reshape(-1)
        if tau.shape != (2,):
            raise ValueError(f"torque_law must return two torques, got shape {tau.shape}")
        return tau

    def rhs(t, x):
        q, qd = x[:2], x[2:]
        return np.concatenate([qd, arm.forward_dynamics(q, qd, torque(t, q, qd))])

    def runaway(t, x):
        return max_speed - np.max(np.abs(x[2:]))

    runaway.terminal = True

    try:
        sol = solve_ivp(rhs, (t0, t1), np.r_[q0, qd0], method=method, t_eval=t_eval,
                        rtol=rtol, atol=atol, events=runaway, max_step=max_step)
    except ValueError as exc:
        if "finite" in str(exc).lower():
            raise SimulationError(f"integration produced non-finite values: {exc}") from exc
        if "method" in str(exc).lower():
            raise ValueError(f"method: {exc}") from None
        raise
    if sol.status == 1:
        raise SimulationError(
            f"diverged: a joint rate exceeded max_speed={max_speed:g} rad/s "
            f"at t={sol.t_events[0][0]:.6g} s"
        )
    if sol.status != 0:
        raise SimulationError(f"integration failed ({method}): {sol.message}")
    x = sol.y.T
    if not np.all(np.isfinite(x)):
        raise SimulationError("integration returned non-finite states")
    tau = np.array([torque(t, xi[:2], xi[2:]) for t, xi in zip(sol.t, x, strict=True)])
    return pd.DataFrame(np.column_stack([sol.t, x, tau]), columns=COLUMNS)

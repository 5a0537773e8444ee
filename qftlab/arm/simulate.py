"""Nonlinear simulation of the arm: under any torque law, and in the closed loop of Fig. 12.

* :func:`simulate` — the arm under a torque law ``tau(t, q, q')`` by ``solve_ivp`` (Radau by
  default: high-gain laws make the arm stiff).
* :func:`closed_loop` — prefilter, controller and arm along a desired joint trajectory. The
  prefilters and the control laws come from :mod:`qftlab.arm.laws`; the loop is one stiff
  ODE (:class:`ClosedLoop`) integrated by the fixed-step Rosenbrock method :data:`ROS4` on a
  schedule fixed in advance (:func:`step_schedule`), so that round-off cannot change a step:
  the result is a smooth function of the inputs, the same to about 1e-11 on every machine.
* :func:`run_metrics`, :func:`run_batch`, :func:`run_scaled` — the errors and torques of runs
  (one task of a Monte-Carlo campaign, :mod:`qftlab.arm.nonlinear`).

A failed or diverging integration raises ``SimulationError``; it never returns quiet NaNs.

The module is a little over the package's usual ~800 lines and stays one: the closed loop's
state layout (angles, rates, two states per joint law) is shared by the ODE and its Jacobian
(:class:`ClosedLoop`), the ROS4 kernel that unpacks it into scalars, the dense output and the
runner that sets the initial state and writes the frame, so a split would spread one
numerical scheme, and the loop's internals, over two modules.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from scipy.interpolate import make_interp_spline

from .. import _validate as V
from .laws import JointLaw, PrefilteredCommand, joint_law, prefilter_realization, two_joints
from .robot import TwoLinkArm

__all__ = ["ClosedLoop", "DEFAULT_STEP", "ROS4", "RUN_METRICS", "SimulationError",
           "closed_loop", "run_batch", "run_metrics", "run_scaled", "simulate", "step_schedule",
           "zero_torque"]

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


# ============================================================================ the closed loop
# Fig. 12 of the paper: desired joint trajectory -> prefilter -> error -> controller -> arm.
CLOSED_LOOP_COLUMNS = ["t", "r1", "r2", "rf1", "rf2", "q1", "q2", "qd1", "qd2", "e1", "e2",
                       "ef1", "ef2", "x", "y", "x_d", "y_d", "tip_err", "tau1", "tau2"]

#: The fixed-step integrator: ROS4, the L-stable 4-stage Rosenbrock method of order 4 of
#: Hairer & Wanner (Solving ODEs II, Sec. IV.7, Table 7.1), in the W-transformed form
#: ``(I/(γh) − J) U_i = f(t + α_i h, x + Σ a_ij U_j) + Σ (c_ij/h) U_j + γ_i h ∂f/∂t``,
#: ``x_new = x + Σ m_i U_i``. Stage 4 is evaluated where stage 3 is (a_4j = a_3j).
ROS4 = {
    "gamma": 0.5728160624821349,
    "a": ((), (2.0,), (1.8679481466559786, 0.23444556814091), (1.8679481466559786,
                                                                0.23444556814091, 0.0)),
    "c": ((), (-7.1376499213588991,), (2.5809235306935996, 0.6516298653277054),
          (-2.1371152877552761, -0.3214695297257358, -0.6949660544490384)),
    "m": (2.2555662310268407, 0.2870550595798414, 0.4353119671472782, 1.0935076529988492),
    "alpha": (0.0, 1.1456321249642698, 0.655214977162467, 0.655214977162467),
    "gamma_i": (0.5728160624821349, -1.7691770777109217, 0.75929394500212,
                -0.1048946262078667),
}
#: Default step of the fixed-step integrator after the graded start, s.
DEFAULT_STEP = 4e-3
#: The graded start: the first step (s) and the growth factor per step up to ``step``.
FIRST_STEP, STEP_GROWTH = 2e-5, 1.05


# ------------------------------------------------------------------ the closed-loop ODE
class ClosedLoop:
    """The nonlinear closed loop of Fig. 12 as one ODE, with its analytic Jacobian.

    State ``x = (q1, q2, q1', q2', x_c1, x_c2)``, eight numbers: joint angles (rad) and rates
    (rad/s) of the arm and two states of each joint's control law
    (:class:`~qftlab.arm.laws.JointLaw`, padded with idle states to two; for the ideal PID
    the error integral, rad·s, and an idle zero). The prefiltered command ``r_f(t)`` and
    its rate come from a :class:`~qftlab.arm.laws.PrefilteredCommand` (the prefilters are
    linear and do not see the arm). Per
    joint, ``e = r_f − q``, ``x_c' = A x_c + B e``, ``tau = C·x_c + D e + kd (r_f' − q')``,
    and the arm ``M(q) q'' + C(q, q') q' + G(q) = tau`` (no gravity compensation: the
    controller holds the arm against gravity, as in the paper's block diagram).

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        The plant (possibly scaled: the model error).
    laws : sequence of two JointLaw
    command : PrefilteredCommand
    """

    def __init__(self, arm: TwoLinkArm, laws, command: PrefilteredCommand):
        V.instance(arm, TwoLinkArm, "arm", "a qftlab.arm.robot.TwoLinkArm")
        laws = two_joints(laws, "laws", "JointLaw")
        for j, law in enumerate(laws, start=1):
            V.instance(law, JointLaw, f"laws[{j}]", "a JointLaw (simulate.joint_law)")
        V.instance(command, PrefilteredCommand, "command",
                   "a PrefilteredCommand of the trajectory and the prefilters")
        for j, law in enumerate(laws, start=1):
            if law.order > 2:
                raise ValueError(f"laws[{j}] has {law.order} states; the closed loop takes "
                                 "control laws of order <= 2 per joint (PID, PI, filtered "
                                 "PID, lead-lag with integrator)")
        self.arm, self.command = arm, command
        self.laws = [law.padded(2) for law in laws]
        c = arm.coefficients()
        self._c = (c["M11_const"], c["M11_cos"], c["M12_const"], c["M12_cos"], c["M22"],
                   c["G1_cos_q1"], c["G_cos_q12"])
        self.slices = (slice(4, 6), slice(6, 8))
        self.size = 8

    def _arm(self, q1, q2, w1, w2, tau1, tau2):
        """Accelerations and the arm's part of their Jacobian (torques held fixed)."""
        m11c, m11k, m12c, m12k, m22, g1, g12 = self._c
        c2, s2 = math.cos(q2), math.sin(q2)
        c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
        m11 = m11c + m11k * c2
        m12 = m12c + m12k * c2
        h = m12k * s2
        v1 = tau1 + h * (2.0 * w1 * w2 + w2 * w2) - g1 * math.cos(q1) - g12 * c12
        v2 = tau2 - h * w1 * w1 - g12 * c12
        det = m11 * m22 - m12 * m12
        i11, i12, i22 = m22 / det, -m12 / det, m11 / det
        a1 = i11 * v1 + i12 * v2
        a2 = i12 * v1 + i22 * v2
        hq = m12k * c2
        gs = g12 * s12
        dv1q1, dv1q2 = g1 * math.sin(q1) + gs, hq * (2.0 * w1 * w2 + w2 * w2) + gs
        dv2q2 = -hq * w1 * w1 + gs
        dv1w1, dv1w2, dv2w1 = 2.0 * h * w2, 2.0 * h * (w1 + w2), -2.0 * h * w1
        dm11, dm12 = -m11k * s2, -m12k * s2
        r1, r2 = dm11 * a1 + dm12 * a2, dm12 * a1
        Aq = ((i11 * dv1q1 + i12 * gs, i11 * dv1q2 + i12 * dv2q2 - i11 * r1 - i12 * r2),
              (i12 * dv1q1 + i22 * gs, i12 * dv1q2 + i22 * dv2q2 - i12 * r1 - i22 * r2))
        Bw = ((i11 * dv1w1 + i12 * dv2w1, i11 * dv1w2), (i12 * dv1w1 + i22 * dv2w1, i12 * dv1w2))
        return a1, a2, (i11, i12, i22), Aq, Bw

    def torques(self, t, x) -> np.ndarray:
        """Joint torques ``(len(t), 2)`` in N·m of states ``x`` ``(len(t), size)`` at the
        times ``t`` (s)."""
        x = np.atleast_2d(np.asarray(x, float))
        rf, vf, _ = self.command.values(np.atleast_1d(t))
        out = np.empty((x.shape[0], 2))
        for j, (law, sl) in enumerate(zip(self.laws, self.slices, strict=True)):
            e = rf[:, j] - x[:, j]
            out[:, j] = (x[:, sl] * law.C).sum(axis=1) + law.D * e + law.kd * (vf[:, j]
                                                                              - x[:, 2 + j])
        return out

    def rhs(self, t, x) -> np.ndarray:
        """``dx/dt`` at time ``t`` (s)."""
        return self.rhs_jacobian(t, x)[0]

    def jacobian(self, t, x) -> np.ndarray:
        """The exact ``∂(dx/dt)/∂x``, shape ``(size, size)``."""
        return self.rhs_jacobian(t, x)[1]

    def rhs_jacobian(self, t, x):
        """``(dx/dt, ∂(dx/dt)/∂x)`` at time ``t`` (s)."""
        x = np.asarray(x, float)
        rf, vf, _ = (v[0] for v in self.command.values([t]))
        f = np.zeros(self.size)
        J = np.zeros((self.size, self.size))
        tau, dtau = [], []
        for j, (law, sl) in enumerate(zip(self.laws, self.slices, strict=True)):
            e = rf[j] - x[j]
            f[sl] = law.A @ x[sl] + law.B * e
            J[sl, sl] = law.A
            J[sl, j] = -law.B
            tau.append(float(law.C @ x[sl]) + law.D * e + law.kd * (vf[j] - x[2 + j]))
            dtau.append((sl, law))
        a1, a2, (i11, i12, i22), Aq, Bw = self._arm(*x[:4], *tau)
        f[:2] = x[2:4]
        f[2:4] = a1, a2
        J[0, 2] = J[1, 3] = 1.0
        J[2:4, 0:2] = Aq
        J[2:4, 2:4] = Bw
        minv = np.array([[i11, i12], [i12, i22]])
        for j, (sl, law) in enumerate(dtau):
            # the torque of joint j: d/dq_j = -D, d/dw_j = -kd, d/dx_c = C
            J[2:4, j] -= minv[:, j] * law.D
            J[2:4, 2 + j] -= minv[:, j] * law.kd
            J[2:4, sl] += np.outer(minv[:, j], law.C)
        return f, J


def step_schedule(t0: float, t1: float, step: float = DEFAULT_STEP) -> np.ndarray:
    """The step sizes (s) of the fixed-step integration from ``t0`` to ``t1``.

    A graded start — the first step :data:`FIRST_STEP` (20 µs), each next one
    :data:`STEP_GROWTH` (5 %) longer — resolves the start, where the loop's fastest modes
    (some 10³–10⁴ 1/s) carry the transient of the "zero condition"; then uniform steps of at
    most ``step`` up to ``t1``. The schedule depends on ``t0, t1, step`` alone, never on the
    solution, so round-off cannot change it.

    Parameters
    ----------
    t0, t1 : float
        Start and end time in s, ``t1 > t0``.
    step : float
        The largest step in s (> 0).

    Returns
    -------
    ndarray
        Step sizes in s, summing to ``t1 − t0``.
    """
    t0, t1 = V.real(t0, "t0", unit="(s)"), V.real(t1, "t1", unit="(s)")
    step = V.real(step, "step", positive=True, unit="(s)")
    if not t1 > t0:
        raise ValueError(f"t1 must be after t0, got t0={t0!r}, t1={t1!r}")
    if (t1 - t0) / step > 1e7:
        raise ValueError(f"step {step!r} s gives more than 1e7 steps from t0={t0:g} to "
                         f"t1={t1:g} s; give a larger step or a shorter span")
    graded, t, h = [], t0, FIRST_STEP
    while h < step and t + h < t1 - step:
        graded.append(h)
        t += h
        h *= STEP_GROWTH
    n = max(1, math.ceil((t1 - t) / step - 1e-9))
    return np.r_[graded, np.full(n, (t1 - t) / n)]


def _rosenbrock(loop: ClosedLoop, t0: float, x0, steps, max_speed: float):
    """ROS4 on ``steps`` with the garbage collector paused: the kernel allocates many small
    lists and no cycles, and the collector's passes over them cost more than the steps."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _rosenbrock_steps(loop, t0, x0, steps, max_speed)
    finally:
        if enabled:
            gc.enable()


def _rosenbrock_steps(loop: ClosedLoop, t0: float, x0, steps, max_speed: float):
    """Fixed-step ROS4 integration of ``loop`` from ``x0`` at ``t0`` over ``steps`` (s).

    Returns the step times, the states and their derivatives there (arrays). The linear
    system of each stage, ``(I/(γh) − J) U = R``, is solved by elimination in the loop's
    structure: the control-law states and the angles in terms of the rates, then a 2 × 2
    system for the rates. Written out in scalars, state ``(q1, q2, w1, w2, u1, u2, v1, v2)``
    (``u``, ``v``: the two states of each joint's law): a 6 s run is some 1600 steps of
    four stages, and Python's per-operation cost is what a run costs.
    """
    gam = ROS4["gamma"]
    (a21,), (a31, a32), _ = ROS4["a"][1:]
    (c21,), (c31, c32), (c41, c42, c43) = ROS4["c"][1:]
    m1, m2, m3, m4 = ROS4["m"]
    _, al2, al3, _ = ROS4["alpha"]
    g1, g2, g3, g4 = ROS4["gamma_i"]
    steps = np.asarray(steps, float)
    ts = t0 + np.r_[0.0, np.cumsum(steps)]
    stage_t = np.stack([ts[:-1], ts[:-1] + al2 * steps, ts[:-1] + al3 * steps], axis=1)
    # per step: rf, vf at the three stage times (joints 1, 2) and af at the first
    rf, vf, af = loop.command.values(stage_t.ravel())
    ref = np.concatenate([rf.reshape(-1, 6), vf.reshape(-1, 6), af[::3]], axis=1).tolist()
    law1, law2 = loop.laws
    (A1, A1b), B1, C1 = law1.A.tolist(), law1.B.tolist(), law1.C.tolist()
    (A2, A2b), B2, C2 = law2.A.tolist(), law2.B.tolist(), law2.C.tolist()
    ((A1aa, A1ab), (A1ba, A1bb)), (B1a, B1b), (C1a, C1b) = (A1, A1b), B1, C1
    ((A2aa, A2ab), (A2ba, A2bb)), (B2a, B2b), (C2a, C2b) = (A2, A2b), B2, C2
    D1, kd1, D2, kd2 = law1.D, law1.kd, law2.D, law2.kd
    m11c, m11k, m12c, m12k, m22, gr1, gr12 = loop._c
    cos, sin = math.cos, math.sin

    def f_at(q1, q2, w1, w2, u1, u2, v1, v2, rf1, rf2, vf1, vf2):
        """dx/dt at one stage."""
        e1, e2 = rf1 - q1, rf2 - q2
        c2 = cos(q2)
        c12 = cos(q1 + q2)
        m11 = m11c + m11k * c2
        m12 = m12c + m12k * c2
        hh = m12k * sin(q2)
        V1 = (C1a * u1 + C1b * u2 + D1 * e1 + kd1 * (vf1 - w1) + hh * (2.0 * w1 * w2 + w2 * w2)
              - gr1 * cos(q1) - gr12 * c12)
        V2 = C2a * v1 + C2b * v2 + D2 * e2 + kd2 * (vf2 - w2) - hh * w1 * w1 - gr12 * c12
        det = m11 * m22 - m12 * m12
        return (w1, w2, (m22 * V1 - m12 * V2) / det, (m11 * V2 - m12 * V1) / det,
                A1aa * u1 + A1ab * u2 + B1a * e1, A1ba * u1 + A1bb * u2 + B1b * e1,
                A2aa * v1 + A2ab * v2 + B2a * e2, A2ba * v1 + A2bb * v2 + B2b * e2)

    def laws_at(h):
        """Per step size: sigma = 1/(gamma h), then per law P = (sigma I - A)^-1 (4
        entries), P B, C P and the law's transfer function at s = sigma."""
        sig = 1.0 / (gam * h)
        out = [sig]
        for (aa, ab), (ba, bb), (Ba, Bb), (Ca, Cb), D in ((A1, A1b, B1, C1, D1),
                                                          (A2, A2b, B2, C2, D2)):
            det = (sig - aa) * (sig - bb) - ab * ba
            Paa, Pab, Pba, Pbb = (sig - bb) / det, ab / det, ba / det, (sig - aa) / det
            PBa, PBb = Paa * Ba + Pab * Bb, Pba * Ba + Pbb * Bb
            out += [Paa, Pab, Pba, Pbb, PBa, PBb, Ca * Paa + Cb * Pba, Ca * Pab + Cb * Pbb,
                    Ca * PBa + Cb * PBb + D]
        return out

    xs = [tuple(map(float, x0))]
    fs = []
    q1, q2, w1, w2, u1, u2, v1, v2 = xs[0]
    h_prev = None
    for n, h in enumerate(steps.tolist()):
        if h != h_prev:
            (sig, P1aa, P1ab, P1ba, P1bb, PB1a, PB1b, CP1a, CP1b, k1, P2aa, P2ab, P2ba, P2bb,
             PB2a, PB2b, CP2a, CP2b, k2) = laws_at(h)
            isig = 1.0 / sig
            h_prev = h
        (ra1, ra2, rb1, rb2, rc1, rc2, va1, va2, vb1, vb2, vc1, vc2, fa1, fa2) = ref[n]
        # stage 1: f, and the Jacobian's arm blocks Aq = d(acc)/dq, Bw = d(acc)/dw
        e1, e2 = ra1 - q1, ra2 - q2
        c2, s2 = cos(q2), sin(q2)
        c12, s12 = cos(q1 + q2), sin(q1 + q2)
        m11 = m11c + m11k * c2
        m12 = m12c + m12k * c2
        hh = m12k * s2
        V1 = (C1a * u1 + C1b * u2 + D1 * e1 + kd1 * (va1 - w1) + hh * (2.0 * w1 * w2 + w2 * w2)
              - gr1 * cos(q1) - gr12 * c12)
        V2 = C2a * v1 + C2b * v2 + D2 * e2 + kd2 * (va2 - w2) - hh * w1 * w1 - gr12 * c12
        det = m11 * m22 - m12 * m12
        i11, i12, i22 = m22 / det, -m12 / det, m11 / det
        acc1 = i11 * V1 + i12 * V2
        acc2 = i12 * V1 + i22 * V2
        F1 = (w1, w2, acc1, acc2, A1aa * u1 + A1ab * u2 + B1a * e1,
              A1ba * u1 + A1bb * u2 + B1b * e1, A2aa * v1 + A2ab * v2 + B2a * e2,
              A2ba * v1 + A2bb * v2 + B2b * e2)
        fs.append(F1)
        hq, gs = m12k * c2, gr12 * s12
        dv1q1, dv1q2 = gr1 * sin(q1) + gs, hq * (2.0 * w1 * w2 + w2 * w2) + gs
        dv2q2 = -hq * w1 * w1 + gs
        dv1w1, dv1w2, dv2w1 = 2.0 * hh * w2, 2.0 * hh * (w1 + w2), -2.0 * hh * w1
        r1 = -m11k * s2 * acc1 - m12k * s2 * acc2
        r2 = -m12k * s2 * acc1
        Aqaa, Aqab = i11 * dv1q1 + i12 * gs, i11 * dv1q2 + i12 * dv2q2 - i11 * r1 - i12 * r2
        Aqba, Aqbb = i12 * dv1q1 + i22 * gs, i12 * dv1q2 + i22 * dv2q2 - i12 * r1 - i22 * r2
        # the 2 x 2 system for the rates' increments (the other states eliminated)
        d1, d2 = k1 * isig + kd1, k2 * isig + kd2
        S11 = sig - Aqaa * isig - (i11 * dv1w1 + i12 * dv2w1) + i11 * d1
        S12 = -Aqab * isig - i11 * dv1w2 + i12 * d2
        S21 = -Aqba * isig - (i12 * dv1w1 + i22 * dv2w1) + i12 * d1
        S22 = sig - Aqbb * isig - i12 * dv1w2 + i22 * d2
        det = S11 * S22 - S12 * S21
        T11, T12, T21, T22 = S22 / det, -S12 / det, -S21 / det, S11 / det
        # the explicit time derivative of f (through r_f, r_f'), times h
        ut1, ut2 = D1 * va1 + kd1 * fa1, D2 * va2 + kd2 * fa2
        ht3, ht4 = h * (i11 * ut1 + i12 * ut2), h * (i12 * ut1 + i22 * ut2)
        ht5, ht6, ht7, ht8 = h * B1a * va1, h * B1b * va1, h * B2a * va2, h * B2b * va2

        def solve(R1, R2, R3, R4, R5, R6, R7, R8, isig=isig, k1=k1, k2=k2, CP1a=CP1a,
                  CP1b=CP1b, CP2a=CP2a, CP2b=CP2b, Aqaa=Aqaa, Aqab=Aqab, Aqba=Aqba, Aqbb=Aqbb,
                  i11=i11, i12=i12, i22=i22, T11=T11, T12=T12, T21=T21, T22=T22, P1aa=P1aa,
                  P1ab=P1ab, P1ba=P1ba, P1bb=P1bb, PB1a=PB1a, PB1b=PB1b, P2aa=P2aa, P2ab=P2ab,
                  P2ba=P2ba, P2bb=P2bb, PB2a=PB2a, PB2b=PB2b):
            """U of (sigma I - J) U = R, by elimination (this step's constants bound)."""
            q1s, q2s = R1 * isig, R2 * isig
            rho1 = CP1a * R5 + CP1b * R6 - k1 * q1s
            rho2 = CP2a * R7 + CP2b * R8 - k2 * q2s
            b1 = R3 + Aqaa * q1s + Aqab * q2s + i11 * rho1 + i12 * rho2
            b2 = R4 + Aqba * q1s + Aqbb * q2s + i12 * rho1 + i22 * rho2
            uw1 = T11 * b1 + T12 * b2
            uw2 = T21 * b1 + T22 * b2
            uq1, uq2 = q1s + uw1 * isig, q2s + uw2 * isig
            return (uq1, uq2, uw1, uw2, P1aa * R5 + P1ab * R6 - PB1a * uq1,
                    P1ba * R5 + P1bb * R6 - PB1b * uq1, P2aa * R7 + P2ab * R8 - PB2a * uq2,
                    P2ba * R7 + P2bb * R8 - PB2b * uq2)

        f1, f2, f3, f4, f5, f6, f7, f8 = F1
        U = solve(f1, f2, f3 + g1 * ht3, f4 + g1 * ht4, f5 + g1 * ht5, f6 + g1 * ht6,
                  f7 + g1 * ht7, f8 + g1 * ht8)
        a1, a2, a3, a4, a5, a6, a7, a8 = U
        # stage 2
        f1, f2, f3, f4, f5, f6, f7, f8 = f_at(
            q1 + a21 * a1, q2 + a21 * a2, w1 + a21 * a3, w2 + a21 * a4, u1 + a21 * a5,
            u2 + a21 * a6, v1 + a21 * a7, v2 + a21 * a8, rb1, rb2, vb1, vb2)
        c = c21 / h
        b1, b2, b3, b4, b5, b6, b7, b8 = solve(
            f1 + c * a1, f2 + c * a2, f3 + c * a3 + g2 * ht3, f4 + c * a4 + g2 * ht4,
            f5 + c * a5 + g2 * ht5, f6 + c * a6 + g2 * ht6, f7 + c * a7 + g2 * ht7,
            f8 + c * a8 + g2 * ht8)
        # stages 3 and 4 (at the same point)
        f1, f2, f3, f4, f5, f6, f7, f8 = f_at(
            q1 + a31 * a1 + a32 * b1, q2 + a31 * a2 + a32 * b2, w1 + a31 * a3 + a32 * b3,
            w2 + a31 * a4 + a32 * b4, u1 + a31 * a5 + a32 * b5, u2 + a31 * a6 + a32 * b6,
            v1 + a31 * a7 + a32 * b7, v2 + a31 * a8 + a32 * b8, rc1, rc2, vc1, vc2)
        ca, cb = c31 / h, c32 / h
        d1, d2, d3, d4, d5, d6, d7, d8 = solve(
            f1 + ca * a1 + cb * b1, f2 + ca * a2 + cb * b2, f3 + ca * a3 + cb * b3 + g3 * ht3,
            f4 + ca * a4 + cb * b4 + g3 * ht4, f5 + ca * a5 + cb * b5 + g3 * ht5,
            f6 + ca * a6 + cb * b6 + g3 * ht6, f7 + ca * a7 + cb * b7 + g3 * ht7,
            f8 + ca * a8 + cb * b8 + g3 * ht8)
        ca, cb, cc = c41 / h, c42 / h, c43 / h
        e1, e2, e3, e4, e5, e6, e7, e8 = solve(
            f1 + ca * a1 + cb * b1 + cc * d1, f2 + ca * a2 + cb * b2 + cc * d2,
            f3 + ca * a3 + cb * b3 + cc * d3 + g4 * ht3,
            f4 + ca * a4 + cb * b4 + cc * d4 + g4 * ht4,
            f5 + ca * a5 + cb * b5 + cc * d5 + g4 * ht5,
            f6 + ca * a6 + cb * b6 + cc * d6 + g4 * ht6,
            f7 + ca * a7 + cb * b7 + cc * d7 + g4 * ht7,
            f8 + ca * a8 + cb * b8 + cc * d8 + g4 * ht8)
        q1 += m1 * a1 + m2 * b1 + m3 * d1 + m4 * e1
        q2 += m1 * a2 + m2 * b2 + m3 * d2 + m4 * e2
        w1 += m1 * a3 + m2 * b3 + m3 * d3 + m4 * e3
        w2 += m1 * a4 + m2 * b4 + m3 * d4 + m4 * e4
        u1 += m1 * a5 + m2 * b5 + m3 * d5 + m4 * e5
        u2 += m1 * a6 + m2 * b6 + m3 * d6 + m4 * e6
        v1 += m1 * a7 + m2 * b7 + m3 * d7 + m4 * e7
        v2 += m1 * a8 + m2 * b8 + m3 * d8 + m4 * e8
        if not (abs(w1) <= max_speed and abs(w2) <= max_speed):
            x = (q1, q2, w1, w2, u1, u2, v1, v2)
            bad = "non-finite states" if not all(map(math.isfinite, x)) else (
                f"a joint rate exceeded max_speed={max_speed:g} rad/s")
            raise SimulationError(f"diverged: {bad} at t={ts[n + 1]:.6g} s")
        xs.append((q1, q2, w1, w2, u1, u2, v1, v2))
    rfe, vfe, _ = (v[-1] for v in loop.command.values(ts[-1:]))
    fs.append(f_at(*xs[-1], rfe[0], rfe[1], vfe[0], vfe[1]))
    return ts, np.array(xs), np.array(fs)


def _dense(ts, xs, fs, t):
    """States at the times ``t`` from the step points.

    The angles come from the interpolating quintic spline through the angles at the step
    points, and the rates are its derivative. The step points' own rates are not used:
    in the stiff loop the method computes the angles to its order (the slow coordinates) but
    the rates, bound to them by the fast modes (some 10³–10⁴ 1/s), with an error a thousand
    times larger (order reduction; about 5e-4 rad/s at 4 ms steps, against 4e-7 rad/s from
    the spline). The control-law states, which follow the error, use cubic Hermite
    interpolation with their derivatives.
    """
    spline = make_interp_spline(ts, xs[:, :2], k=5)
    out = np.empty((t.size, xs.shape[1]))
    out[:, :2] = spline(t)
    out[:, 2:4] = spline.derivative()(t)
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
    h = (ts[k + 1] - ts[k])[:, None]
    s = ((t - ts[k]) / h[:, 0])[:, None]
    s2, s3 = s * s, s * s * s
    out[:, 4:] = ((2 * s3 - 3 * s2 + 1) * xs[k, 4:] + (s3 - 2 * s2 + s) * h * fs[k, 4:]
                  + (-2 * s3 + 3 * s2) * xs[k + 1, 4:] + (s3 - s2) * h * fs[k + 1, 4:])
    return out


def closed_loop(
    arm: TwoLinkArm,
    trajectory,
    controllers,
    prefilters,
    gain_scale: float = 1.0,
    integral0: str = "zero",
    t_eval=None,
    method: str = "rosenbrock",
    step: float = DEFAULT_STEP,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    max_speed: float = 1e3,
) -> pd.DataFrame:
    """Simulate the nonlinear closed loop of Fig. 12 along a desired joint trajectory.

    The arm starts at rest on the trajectory's first point, the prefilters at rest on the same
    point; the control laws' states start at zero (``integral0="zero"``: the paper's "zero
    condition", so at ``t = 0`` nothing yet holds the arm against gravity) or with the error
    integral that holds the arm there (``"hold"``: ``ki z(0) = G(q(0))``; the law needs an
    integrator).

    The default integrator is fixed-step: ROS4 (:data:`ROS4`, order 4, L-stable, the exact
    Jacobian, no iteration) on the schedule of :func:`step_schedule`. No step depends on an
    error estimate, so the result is a smooth function of the inputs: round-off (other BLAS
    kernels, another machine) moves it by about 1e-13 relative, not by the tolerance. With
    the default 4 ms step the errors and torques of a 6 s run agree with a tight adaptive
    solution (Radau, rtol 1e-11) to about 1e-6 relative (``tests/test_simulate_closed_loop``).

    Parameters
    ----------
    arm : qftlab.arm.robot.TwoLinkArm
        The plant; ``arm.scaled(1.2)`` for the paper's +20 % model error (the controller
        stays fixed).
    trajectory : qftlab.arm.paths.Trajectory
        Desired joint angles and rates, uniformly sampled (e.g. a Cartesian path through
        ``paths.cartesian_to_joint``); interpolated by cubic Hermite splines.
    controllers : dict {1: ..., 2: ...} or sequence of two
        Per joint an ideal PID (``kp, ki, kd``; the derivative ``kd (r_f' − q')`` exact from
        states), a PID with a derivative filter (``kp, ki, kd, tau``) or a proper rational
        controller (``num, den``); see :func:`joint_law`.
    prefilters : dict {1: ..., 2: ...} or sequence of two
        Per joint a ``controllers.Prefilter`` (``p1, p2``) or any proper, stable prefilter
        given by ``num, den`` (e.g. ``{"num": [...], "den": [...]}``); see
        :func:`prefilter_realization`.
    gain_scale : float
        Factor on the controllers' output (the paper's gain study: 0.5, 2), in (0, 100].
    integral0 : {"zero", "hold"}
        Initial state of the control laws (above).
    t_eval : array_like, optional
        Output times in s; default the trajectory's samples.
    method : {"rosenbrock", "LSODA", "Radau", "BDF"}
        The fixed-step ROS4 (default), or an adaptive ``solve_ivp`` method given the analytic
        Jacobian (for cross-checks: its step choices depend on round-off).
    step : float
        Largest step of the fixed-step method, s (default 4 ms).
    rtol, atol : float
        Tolerances of the adaptive methods (``atol`` in the states' units: rad, rad/s,
        rad·s).
    max_speed : float
        A joint rate above this (rad/s) is divergence.

    Returns
    -------
    pandas.DataFrame
        At ``t_eval``: ``t``; desired ``r1, r2``, prefiltered ``rf1, rf2`` and actual
        ``q1, q2`` joint angles (rad), rates ``qd1, qd2``; errors against the desired
        ``e = r − q`` and against the prefiltered command ``ef = rf − q`` (rad); the tip
        ``x, y`` of the arm and the desired tip ``x_d, y_d`` (forward kinematics of ``r`` on
        the same arm) and their distance ``tip_err``, m; the torques ``tau1, tau2``, N·m.

    Raises
    ------
    SimulationError
        If the integration fails or a joint rate exceeds ``max_speed``; the message gives the
        time (s) at which it happened.
    """
    V.instance(arm, TwoLinkArm, "arm", "a qftlab.arm.robot.TwoLinkArm")
    laws, command = _prepare(trajectory, controllers, prefilters, gain_scale)
    opts = _options(trajectory, integral0, t_eval, method, step, rtol, atol, max_speed)
    return _run(arm, laws, command, **opts)


def _prepare(trajectory, controllers, prefilters, gain_scale):
    """The checked control laws and the prefiltered command of a run."""
    for attr in ("t", "q", "qd"):
        if not hasattr(trajectory, attr):
            raise TypeError("trajectory must be a qftlab.arm.paths.Trajectory (t, q, qd)")
    scale = V.real(gain_scale, "gain_scale", positive=True)
    if not scale <= 100:
        raise ValueError(f"gain_scale must be at most 100 (a factor on the controllers' "
                         f"output), got {gain_scale!r}")
    laws = [joint_law(c, f"controllers[{j}]").scaled(scale)
            for j, c in enumerate(two_joints(controllers, "controllers", "controllers.PID"), 1)]
    for j, law in enumerate(laws, start=1):
        if law.order > 2:
            raise ValueError(f"controllers[{j}] has {law.order} states; closed_loop takes "
                             "controllers of order <= 2 (PID, PI, filtered PID, lead-lag "
                             "with an integrator)")
    filters = [prefilter_realization(f, f"prefilters[{j}]") for j, f in
               enumerate(two_joints(prefilters, "prefilters", "controllers.Prefilter"), 1)]
    return laws, PrefilteredCommand(trajectory, filters)


def _options(trajectory, integral0="zero", t_eval=None, method="rosenbrock",
             step=DEFAULT_STEP, rtol=1e-10, atol=1e-13, max_speed=1e3) -> dict:
    """The checked options of :func:`closed_loop` (all but the arm, laws and command)."""
    t = np.asarray(trajectory.t, float)
    V.choice(integral0, "integral0", ("zero", "hold"))
    V.choice(method, "method", ("rosenbrock", "LSODA", "Radau", "BDF"))
    step = V.real(step, "step", positive=True, unit="(s)")
    if not 1e-6 <= step <= 0.05:
        raise ValueError(f"step must be in [1e-6, 0.05] s, got {step!r}")
    rtol = V.real(rtol, "rtol", positive=True)
    atol = V.real(atol, "atol", positive=True)
    # beyond these the solver only grinds (or cannot reach the tolerance at all)
    if not 1e-13 <= rtol <= 0.1:
        raise ValueError(f"rtol must be in [1e-13, 0.1], got {rtol!r}")
    if not 1e-16 <= atol <= 1e-2:
        raise ValueError(f"atol must be in [1e-16, 1e-2] (rad, rad/s, rad·s), got {atol!r}")
    max_speed = V.real(max_speed, "max_speed", positive=True, unit="(rad/s)")
    if t_eval is None:
        t_eval = t
    t_eval = V.real_array(t_eval, "t_eval", what="output times in s")
    if t_eval.ndim != 1 or np.any(np.diff(t_eval) <= 0) or t_eval[0] < t[0] or (
            t_eval[-1] > t[-1]):
        raise ValueError("t_eval must be strictly increasing times inside the trajectory")
    return {"integral0": integral0, "t_eval": t_eval, "method": method, "step": step,
            "rtol": rtol, "atol": atol, "max_speed": max_speed}


def _run(arm, laws, command, integral0, t_eval, method, step, rtol, atol, max_speed):
    """One run of the closed loop (checked arguments): the frame of :func:`closed_loop`."""
    loop = ClosedLoop(arm, laws, command)
    q0 = command.reference.values([command.t0])[0]
    x0 = np.zeros(loop.size)
    x0[0:2] = q0
    if integral0 == "hold":
        g = arm.gravity(q0)
        for j, (law, sl) in enumerate(zip(laws, loop.slices, strict=True)):
            k = law.integrator
            if k is not None and law.C[k] != 0:
                x0[sl][k] = g[j] / law.C[k]  # tau = C x_c holds gravity at e = 0
    t0, t1 = command.t0, command.t0 + command.n * command.dt
    if method == "rosenbrock":
        ts, xs, fs = _rosenbrock(loop, t0, x0, step_schedule(t0, t1, step), max_speed)
        x = _dense(ts, xs, fs, t_eval)
    else:
        x = _adaptive(loop, t0, t1, x0, t_eval, method, rtol, atol, max_speed)
    r = command.reference.values(t_eval)
    rf = command.values(t_eval)[0]
    tau = loop.torques(t_eval, x)
    tip_x, tip_y = arm.forward_kinematics(x[:, 0:2])
    des_x, des_y = arm.forward_kinematics(r)
    cols = [t_eval, r[:, 0], r[:, 1], rf[:, 0], rf[:, 1], x[:, 0], x[:, 1], x[:, 2], x[:, 3],
            r[:, 0] - x[:, 0], r[:, 1] - x[:, 1], rf[:, 0] - x[:, 0], rf[:, 1] - x[:, 1],
            tip_x, tip_y, des_x, des_y, np.hypot(tip_x - des_x, tip_y - des_y), tau[:, 0],
            tau[:, 1]]
    return pd.DataFrame(np.column_stack(cols), columns=CLOSED_LOOP_COLUMNS)


def _adaptive(loop, t0, t1, x0, t_eval, method, rtol, atol, max_speed):
    """States at ``t_eval`` by an adaptive ``solve_ivp`` method with the analytic Jacobian."""
    def runaway(tt, x):
        return max_speed - max(abs(x[2]), abs(x[3]))

    runaway.terminal = True
    sol = solve_ivp(loop.rhs, (t0, t1), x0, method=method, t_eval=t_eval, jac=loop.jacobian,
                    rtol=rtol, atol=atol, events=runaway)
    if sol.status == 1:
        raise SimulationError(
            f"diverged: a joint rate exceeded max_speed={max_speed:g} rad/s at "
            f"t={sol.t_events[0][0]:.6g} s")
    if sol.status != 0 or not np.all(np.isfinite(np.asarray(sol.y, dtype=float))):
        ts = np.asarray(sol.t, dtype=float)
        t_fail = float(ts[-1]) if ts.size else t0
        raise SimulationError(f"closed-loop integration failed ({method}) at t={t_fail:.6g} s: "
                              f"{sol.message}")
    return sol.y.T


RUN_METRICS = ["max_abs_err_q1", "max_abs_err_q2", "rms_err_q1", "rms_err_q2",
               "max_cartesian_err_m", "max_abs_tau1", "max_abs_tau2",
               "max_abs_ferr_q1", "max_abs_ferr_q2"]


def run_metrics(frame: pd.DataFrame) -> dict:
    """Errors and torques of one closed-loop run (a :func:`closed_loop` frame).

    Returns
    -------
    dict
        ``max_abs_err_q1/q2`` and ``rms_err_q1/q2`` of ``r − q`` (rad, against the desired
        path), ``max_cartesian_err_m`` (largest ``tip_err``, m), ``max_abs_tau1/2`` (N·m),
        ``max_abs_ferr_q1/q2`` (``rf − q``, against the prefiltered command, rad: the error
        without the prefilter's own lag).
    """
    need = {"e1", "e2", "ef1", "ef2", "tip_err", "tau1", "tau2"}
    if not isinstance(frame, pd.DataFrame) or not need <= set(frame.columns):
        raise ValueError(f"frame must be a closed_loop frame with the columns {sorted(need)}")
    e = frame[["e1", "e2"]].to_numpy()
    ef = frame[["ef1", "ef2"]].to_numpy()
    tau = frame[["tau1", "tau2"]].to_numpy()
    vals = [*np.abs(e).max(axis=0), *np.sqrt((e * e).mean(axis=0)), frame["tip_err"].max(),
            *np.abs(tau).max(axis=0), *np.abs(ef).max(axis=0)]
    return dict(zip(RUN_METRICS, (float(v) for v in vals), strict=True))


def run_batch(controllers, prefilters, trajectory, arms, kw=None) -> list[dict]:
    """:func:`run_metrics` of :func:`closed_loop` runs of one design on several arms.

    The control laws and the prefiltered command are built once for all the arms (one task
    of a Monte-Carlo campaign).

    Parameters
    ----------
    controllers, prefilters, trajectory
        As for :func:`closed_loop`.
    arms : sequence of dict
        ``TwoLinkArm`` parameters per arm (``m1, m2`` in kg, ``l1, l2`` in m, ``g`` in m/s²).
    kw : dict, optional
        Options of :func:`closed_loop` (``gain_scale``, ``integral0``, ``step``, ...).

    Returns
    -------
    list of dict
        One :func:`run_metrics` dict per arm, in order.
    """
    kw = {} if kw is None else dict(V.mapping(kw, "kw", "a dict of closed_loop options"))
    if isinstance(arms, (str, bytes, Mapping)) or not isinstance(arms, (list, tuple)):
        raise TypeError("arms must be a sequence of dicts of TwoLinkArm parameters")
    plants = []
    for i, params in enumerate(arms):
        params = V.mapping(params, f"arms[{i}]", "a dict of TwoLinkArm parameters")
        try:
            plants.append(TwoLinkArm(**params))
        except TypeError as exc:
            raise TypeError(f"arms[{i}] must name TwoLinkArm parameters (m1, m2, l1, l2, g): "
                            f"{exc}") from None
    unknown = set(kw) - {"gain_scale", "integral0", "t_eval", "method", "step", "rtol", "atol",
                         "max_speed"}
    if unknown:
        raise TypeError(f"kw has unknown closed_loop options {sorted(unknown)}")
    laws, command = _prepare(trajectory, controllers, prefilters, kw.pop("gain_scale", 1.0))
    opts = _options(trajectory, **kw)
    return [run_metrics(_run(arm, laws, command, **opts)) for arm in plants]


def run_scaled(controllers, prefilters, trajectory, arm_params: dict, kw=None) -> dict:
    """:func:`run_metrics` of one :func:`closed_loop` run on ``TwoLinkArm(**arm_params)``
    (``kw`` goes to :func:`closed_loop`); :func:`run_batch` for one arm."""
    arm_params = V.mapping(arm_params, "arm_params", "a dict of TwoLinkArm parameters")
    try:
        TwoLinkArm(**arm_params)
    except TypeError as exc:
        raise TypeError(f"arm_params must name TwoLinkArm parameters (m1, m2, l1, l2, g): "
                        f"{exc}") from None
    return run_batch(controllers, prefilters, trajectory, [arm_params], kw)[0]

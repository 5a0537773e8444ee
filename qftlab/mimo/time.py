"""Step responses of the square closed loop ``y = (I + P G)⁻¹ P G F r`` over the samples.

Every matrix sample's loop is written in state space and stepped by its exact zero-order-hold
discretisation (a step reference is constant, so the discretisation is exact at the sample
times), all samples at once. The realisation:

* each plant element (strictly proper, from its coefficients) in controllable canonical
  form; the outputs and their rates ``ẏ = C A x + C B u`` follow from the states;
* each controller is split into ``k_d s`` plus a proper part (polynomial division:
  an ideal PID is ``k_d s + k_p + k_i/s``, a filtered PID or a rational controller has
  ``k_d = 0``); the derivative acts on the exact error rate ``ė = ṙ_f − ẏ`` (the plant's rate
  and the prefilter's, as a robot controller measures them), never on a differentiated
  signal;
* each prefilter (strictly proper, unit DC gain) in controllable canonical form, its rate
  ``ṙ_f`` exact.

The inputs ``u`` then solve ``(I + K_d C_p B_p) u = ...``, which is solved per sample (an
element of relative degree one makes ``ẏ`` depend on ``u``). Times in s.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .. import _validate as V
from ..controllers import as_controller
from .plant_matrix import PlantMatrix

__all__ = ["settling_times", "step_responses"]


def _ccf(num: np.ndarray, den: np.ndarray, name: str):
    """Controllable canonical form of strictly proper ``num/den`` (rows: samples)."""
    num = np.atleast_2d(np.asarray(num, float))
    den = np.atleast_2d(np.asarray(den, float))
    nz = np.flatnonzero(np.any(den != 0, axis=0))
    den = den[:, nz[0]:]
    n = den.shape[1] - 1
    if num.shape[1] > n:
        if np.any(num[:, : num.shape[1] - n] != 0):
            raise ValueError(f"{name} must be strictly proper for the state-space form")
        num = num[:, num.shape[1] - n:]
    num = np.pad(num, ((0, 0), (n - num.shape[1], 0)))
    lead = den[:, :1]
    a = den[:, 1:] / lead
    b = num / lead
    S = max(num.shape[0], den.shape[0])
    A = np.zeros((S, n, n))
    if n > 1:
        A[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    A[:, -1, :] = -a[:, ::-1]
    B = np.zeros((S, n, 1))
    B[:, -1, 0] = 1.0
    C = np.broadcast_to(b[:, ::-1][:, None, :], (S, 1, n)).copy()
    return A, B, C


def _split(controller, name: str):
    """``(k_d, num, den)``: the controller as ``k_d s + num/den`` with ``num/den`` proper."""
    num, den = as_controller(controller, name).coefficients()
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    rel = (den.size - 1) - (num.size - 1)
    if rel < -1:
        raise ValueError(f"{name} has relative degree {rel}: at most one more zero than "
                         "poles (an ideal PID) can be realised")
    kd = 0.0
    if rel == -1:
        q, r = np.polydiv(num, den)
        kd, num = float(q[0]), np.polyadd(np.array([q[1]]) * den, r) if q.size > 1 else r
        num = np.trim_zeros(np.atleast_1d(num), "f")
        if num.size == 0:
            num = np.array([0.0])
    return kd, num, den


def _proper_ss(num: np.ndarray, den: np.ndarray):
    """``D + C (sI − A)⁻¹ B`` of a proper ``num/den``."""
    n = den.size - 1
    d0 = 0.0
    if num.size == den.size:
        d0 = num[0] / den[0]
        num = np.polysub(num, d0 * den)
        num = num[1:] if num.size > 1 else np.array([0.0])
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), d0
    A, B, C = _ccf(num[None], den[None], "controller")
    return A[0], B[0], C[0], d0


def step_responses(P: PlantMatrix, controllers, prefilters, t, samples=None) -> np.ndarray:
    """Unit-step responses of the square closed loop for every (selected) matrix sample.

    Parameters
    ----------
    P : PlantMatrix
        Rational, strictly proper elements.
    controllers : sequence of n controllers
        The diagonal controller (PID, FilteredPID, Rational, LagLead, SISO TransferFunction).
    prefilters : sequence of n prefilters
        Strictly proper, one per loop (Prefilter, Rational, TransferFunction).
    t : array_like
        Uniform time grid starting at 0 (s).
    samples : array_like of int, optional
        Matrix samples to simulate; default all.

    Returns
    -------
    numpy.ndarray
        ``y[k, m, i, j]``: output ``i`` of sample ``k`` at time ``t[m]`` for a unit step of
        reference ``j`` (the diagonal ``i = j`` is the tracked output, the rest coupling).

    Raises
    ------
    ValueError
        A plant without coefficients, a non-uniform time grid, an element that is not
        strictly proper, or a controller with more than one zero in excess of its poles.
    """
    if not isinstance(P, PlantMatrix):
        raise TypeError(f"P must be a qftlab.mimo.PlantMatrix, got {type(P).__name__}")
    if P.num is None:
        raise ValueError("P must have rational elements (their coefficients are needed)")
    n = P.n
    if not isinstance(controllers, (list, tuple)) or len(controllers) != n:
        raise ValueError(f"controllers must be a list of {n} controllers, one per loop")
    if not isinstance(prefilters, (list, tuple)) or len(prefilters) != n:
        raise ValueError(f"prefilters must be a list of {n} prefilters, one per loop")
    t = V.real_array(t, "t", ndim=1, what="a uniform time grid in s starting at 0")
    if t.size < 2 or t[0] != 0 or not np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9):
        raise ValueError("t must be a uniform time grid starting at 0 (s)")
    idx = np.arange(P.n_samples) if samples is None else np.asarray(samples, int)
    if idx.ndim != 1 or idx.size == 0 or idx.min() < 0 or idx.max() >= P.n_samples:
        raise ValueError(f"samples must be indices in 0..{P.n_samples - 1}")
    S = idx.size
    num, den = P.num[idx], P.den[idx]
    # plant: one block per element, driven by its column's input
    blocks = []
    for i in range(n):
        for j in range(n):
            blocks.append((i, j, *_ccf(num[:, i, j], den[:, i, j], f"P[{i}][{j}]")))
    n_p = sum(b[2].shape[1] for b in blocks)
    Ap = np.zeros((S, n_p, n_p))
    Bp = np.zeros((S, n_p, n))
    Cp = np.zeros((S, n, n_p))
    k = 0
    for i, j, A, B, C in blocks:
        m = A.shape[1]
        Ap[:, k:k + m, k:k + m] = A
        Bp[:, k:k + m, j] = B[:, :, 0]
        Cp[:, i, k:k + m] = C[:, 0, :]
        k += m
    # controllers: k_d s + proper part (A_c, B_c, C_c, D_c) on the error
    parts = [(_split(g, f"controllers[{i}]"), i) for i, g in enumerate(controllers)]
    kd = np.array([p[0][0] for p in parts])
    ctl = [_proper_ss(p[0][1], p[0][2]) for p in parts]
    n_c = sum(c[0].shape[0] for c in ctl)
    # prefilters: strictly proper, unit DC gain
    pre = []
    for i, f in enumerate(prefilters):
        fn, fd = as_controller(f, f"prefilters[{i}]").coefficients()
        A, B, C = _ccf(fn[None], fd[None], f"prefilters[{i}]")
        pre.append((A[0], B[0], C[0]))
    n_f = sum(p[0].shape[0] for p in pre)
    N = n_p + n_c + n_f
    # assemble: u = M^-1 [D_c (r_f − C_p x_p) + C_c x_c + K_d (ṙ_f − C_p A_p x_p)]
    Kd = np.diag(kd)
    Dc = np.diag([c[3] for c in ctl])
    Cc = np.zeros((n, n_c))
    Ac = np.zeros((n_c, n_c))
    Bc = np.zeros((n_c, n))
    Cf = np.zeros((n, n_f))
    CfAf = np.zeros((n, n_f))
    CfBf = np.zeros((n, n))
    Af = np.zeros((n_f, n_f))
    Bf = np.zeros((n_f, n))
    kc = kf = 0
    for i in range(n):
        A, B, C, _ = ctl[i]
        m = A.shape[0]
        Ac[kc:kc + m, kc:kc + m] = A
        Bc[kc:kc + m, i] = B[:, 0]
        Cc[i, kc:kc + m] = C[0]
        kc += m
        A, B, C = pre[i]
        m = A.shape[0]
        Af[kf:kf + m, kf:kf + m] = A
        Bf[kf:kf + m, i] = B[:, 0]
        Cf[i, kf:kf + m] = C[0]
        CfAf[i, kf:kf + m] = (C @ A)[0]
        CfBf[i, i] = (C @ B)[0, 0]
        kf += m
    M = np.eye(n)[None] + Kd[None] @ Cp @ Bp                          # (S, n, n)
    Minv = np.linalg.inv(M)
    # u = Ux X + Ur r
    Ux = np.zeros((S, n, N))
    Ux[:, :, :n_p] = -(Dc[None] @ Cp + Kd[None] @ Cp @ Ap)
    Ux[:, :, n_p:n_p + n_c] = Cc[None]
    Ux[:, :, n_p + n_c:] = (Dc @ Cf + Kd @ CfAf)[None]
    Ux = Minv @ Ux
    Ur = Minv @ (Kd @ CfBf)[None]
    A_cl = np.zeros((S, N, N))
    B_cl = np.zeros((S, N, n))
    A_cl[:, :n_p, :n_p] = Ap
    A_cl[:, :n_p] += Bp @ Ux
    B_cl[:, :n_p] = Bp @ Ur
    # controller states integrate the error e = r_f − y
    A_cl[:, n_p:n_p + n_c, :n_p] = -(Bc[None] @ Cp)
    A_cl[:, n_p:n_p + n_c, n_p:n_p + n_c] = Ac[None]
    A_cl[:, n_p:n_p + n_c, n_p + n_c:] = (Bc @ Cf)[None]
    A_cl[:, n_p + n_c:, n_p + n_c:] = Af[None]
    B_cl[:, n_p + n_c:] = Bf[None]
    h = float(t[1] - t[0])
    aug = np.zeros((S, N + n, N + n))
    aug[:, :N, :N] = A_cl * h
    aug[:, :N, N:] = B_cl * h
    E = expm(aug)
    Phi, Gam = E[:, :N, :N], E[:, :N, N:]
    Cy = np.zeros((S, n, N))
    Cy[:, :, :n_p] = Cp
    x = np.zeros((S, N, n))  # one state trajectory per reference channel
    y = np.empty((S, t.size, n, n))
    for m in range(t.size):
        y[:, m] = Cy @ x
        x = Phi @ x + Gam
    return y


def settling_times(y, t, band: float = 0.02) -> np.ndarray:
    """The time from which every sample's tracked output stays within ``band`` of 1.

    Parameters
    ----------
    y : numpy.ndarray
        ``y[k, m, i, j]`` of :func:`step_responses` (sample ``k``, time ``t[m]``, output
        ``i``, reference ``j``).
    t : array_like
        The time grid of ``y`` (s).
    band : float
        Settling band, a fraction of the unit step (default 0.02, 2 %).

    Returns
    -------
    numpy.ndarray
        ``(n,)``: for each loop ``i`` the first grid time from which ``|y[k, :, i, i] − 1| <=
        band`` for every sample ``k`` (s), so resolved to the grid step; ``nan`` where some
        sample is still outside at the last time.
    """
    y = np.asarray(y)
    t = V.real_array(t, "t", ndim=1, what="the time grid of y in s")
    if y.ndim != 4 or y.shape[1] != t.size or y.shape[2] != y.shape[3]:
        raise ValueError(f"y must be step_responses' (samples, {t.size}, n, n) array, "
                         f"got shape {y.shape}")
    band = V.real(band, "band", positive=True)
    out = np.full(y.shape[2], np.nan)
    for i in range(y.shape[2]):
        outside = (np.abs(y[:, :, i, i] - 1.0) > band).any(axis=0)
        if not outside[-1]:
            last = np.flatnonzero(outside)
            out[i] = t[0] if last.size == 0 else t[last[-1] + 1]
    return out


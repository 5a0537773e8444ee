"""Frequency-domain fit of integrator-lag plants a/(s(s+b)) from input/output records.

This is the Golubev--Horowitz step of the paper (Sec. 2 and 4.2): a transfer function is
obtained by least squares in the frequency domain between the transforms of a recorded
output and the input that produced it.  Here it is done for the element form used by the
paper, ``P(s) = a / (s (s + b))``, for one input and one output (:func:`fit_integrator_lag`)
and for a two-input two-output plant in which every output is explained by both inputs
(:func:`fit_mimo_integrator_lag`).  The arm's identification campaign built on these fits
(torque records of the arm, a fit per motion, the interval family) is
:mod:`qftlab.arm.linearize`; the closed-loop check of the fitted models is
:mod:`qftlab.arm.validation`. The records' check, their finite Fourier transforms and the
default fitting band are :mod:`qftlab.arm.records`.

Method
------
For a record on ``[0, T]`` the finite Fourier transform ``X(w) = int_0^T x(t) exp(-jwt) dt``
of a signal obeying ``y'' + b y' = a u`` satisfies exactly (integration by parts)

.. math::

    s (s + b) Y(w) = a U(w) + n_0 + n_1 s - e^{-sT} (m_0 + m_1 s),   s = jw,

where the four real numbers ``n_0, n_1, m_0, m_1`` collect the boundary values
``y(0), y'(0), y(T), y'(T)`` (e.g. ``n_1 = y(0)``, ``n_0 = y'(0) + b y(0)``).  A record that
is not periodic, such as a rest-to-rest motion with ``y(T) != y(0)``, therefore has no
leakage error provided these *transient terms* are kept.  They are fitted as nuisance
parameters together with ``a`` (the idea of the transient term of frequency-domain system
identification), so neither the end values nor the end velocities of the record need to be
known or zero.

With ``start="rest"`` the record is known to start at rest (``y'(0) = 0``, the level
``y(0)`` fitted): the end values are then not free but follow from the model and the input,
``y(T) - y(0) = a int_0^T h(T - t) u(t) dt`` and ``y'(T) = a int_0^T exp(-b (T - t)) u(t) dt``
with ``h(t) = (1 - exp(-b t))/b``, so the fitted transform is exactly that of the model's own
simulated output and the frequency-domain fit becomes a (frequency-weighted) output-error fit
in time.  This is the right choice for a nonlinear plant identified from rest-to-rest motions:
free transient terms would let an approximate LTI model match the end of the record with end
values it cannot reach by itself, and its simulated output would then drift away from the
data.  ``start="free"`` (the default) suits linear data of unknown initial state.

The fit proceeds in two stages:

1. equation error (linear least squares):
   ``a U - b sY + n_0 + n_1 s - e^{-sT}(m_0 + m_1 s) = s^2 Y`` with each frequency scaled by
   ``1 / |s^2 Y|`` (relative equation error);
2. output error by variable projection: for a trial ``b`` the model
   ``Y_hat = (a U + transient) / (s (s + b))`` is linear in ``a`` and the transient terms,
   which are solved for; ``b`` is then refined by ``scipy.optimize.least_squares``.  The
   residual ``Y - Y_hat`` at every frequency is divided by ``max(|Y_1(w)|, floor)``, where
   ``Y_1`` is the stage-1 model output, so each frequency of the band counts by its relative
   error (the quantity a QFT template depends on) without weights that follow the noise.
   ``|b|`` is bounded by the top frequency of the band: a pole above the band cannot be
   identified from it, and an unbounded ``b`` can degenerate into the integrator
   ``(a/b)/s`` with ``a, b -> infinity``.

For two inputs each output row ``y_i = P_i1 u_1 + P_i2 u_2`` has its own ``b_i1, b_i2``; the
transient terms of the row then have a common denominator ``s (s + b_i1)(s + b_i2)`` with a
second-degree numerator, again linear nuisance parameters.  The row is started from a fit
with a common ``b`` (linear) and refined over ``(b_i1, b_i2)`` by variable projection.

Limits
------
* The model is exact only for linear data; for the nonlinear arm the fitted ``(a, b)`` depend
  on the band and the weighting and describe the record in a least-squares sense only.
* ``a`` and ``b`` are well determined only if the input excites the band where
  ``s (s + b)`` deviates from ``s^2``; for ``b`` much smaller than the lowest frequency of
  the band the data only bound ``b`` (it is then close to a double integrator).
* The two-input fit needs inputs that are not proportional to each other over the band;
  :func:`input_condition_number` measures this and the fit refuses ill-posed data.
* Transforms are computed with composite Simpson quadrature on the samples; the
  discretisation error is of order ``(w h)^4`` (``h`` the sample interval), so the default
  band stops far below the Nyquist frequency.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd
from scipy import linalg, optimize

from .. import _validate as V
from ._lti import simulate_lti as _simulate_lti
from ._lti import uniform_step as _uniform_step
from .records import (
    check_band,
    check_record,
    default_frequencies,
    finite_fourier,
    simpson_weights,
)

__all__ = [
    "ELEMENTS",
    "MimoIntegratorLag",
    "equivalent_diagonal_fit",
    "equivalent_diagonal_response",
    "fit_frequency_response",
    "fit_integrator_lag",
    "fit_mimo_integrator_lag",
    "fit_percent",
    "input_condition_number",
    "mode_growth",
    "integrator_lag_response",
    "response_fit_percent",
    "simulate_integrator_lag",
]

#: The four elements of a 2 × 2 plant: name, output index, input index (0-based).
ELEMENTS = (("P11", 0, 0), ("P12", 0, 1), ("P21", 1, 0), ("P22", 1, 1))
_ELEMENTS = ELEMENTS  # the name the fitting core uses


# ----------------------------------------------------------------------------- least squares
def _realify(a):
    """Stack real and imaginary parts of complex rows (F, k) -> (2F, k)."""
    return np.concatenate([a.real, a.imag], axis=0)


def _solve(cols, rhs):
    """Real least squares for complex columns with column scaling; returns (theta, resid)."""
    A = _realify(cols)
    r = _realify(rhs[:, None])[:, 0]
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    theta, *_ = np.linalg.lstsq(A / scale, r, rcond=1e-13)
    theta = theta / scale
    return theta, r - A @ theta


def _transient_columns(s, T, degree):
    """Columns [1, s, .., s^d, -e^{-sT}, .., -s^d e^{-sT}] of the finite-record transient."""
    powers = np.stack([s**k for k in range(degree + 1)], axis=1)
    return np.concatenate([powers, -np.exp(-s * T)[:, None] * powers], axis=1)


def _impulse_terms(t, u, b, derivative=False):
    """End state of ``1/(s(s+b))`` driven from rest by each input column.

    Returns ``(alpha, gamma)`` of shape (m,): ``x(T) = a alpha`` and ``x'(T) = a gamma`` for
    the element ``a/(s(s+b))`` (Simpson quadrature of the convolution at t = T).  With
    ``derivative=True`` also ``(d alpha/db, d gamma/db)``, exact for the same quadrature.
    """
    tau = t[-1] - t
    bt = np.multiply.outer(tau, b)  # (N, m)
    g = np.exp(-bt)
    # h = (1 - e^{-b tau})/b and dh/db = (tau g - h)/b, both by their Taylor series where
    # b tau is small (the closed forms cancel there); 4 terms reach round-off for |b tau| < 1e-3
    small = np.abs(bt) < 1e-3
    safe_b = np.where(small, 1.0, np.broadcast_to(b, bt.shape))
    h = np.where(small, tau[:, None] * (1 - bt / 2 + bt**2 / 6 - bt**3 / 24 + bt**4 / 120),
                 -np.expm1(-bt) / safe_b)
    wts = simpson_weights(len(t), (t[-1] - t[0]) / (len(t) - 1))
    uw = u * wts[:, None]
    alpha, gamma = np.sum(h * uw, axis=0), np.sum(g * uw, axis=0)
    if not derivative:
        return alpha, gamma
    tau2 = (tau**2)[:, None]
    h_b = np.where(small, tau2 * (-1 / 2 + bt / 3 - bt**2 / 8 + bt**3 / 30 - bt**4 / 144),
                   (tau[:, None] * g - h) / safe_b)
    g_b = -tau[:, None] * g
    return alpha, gamma, np.sum(h_b * uw, axis=0), np.sum(g_b * uw, axis=0)


class _Row:
    """One output row of the fit: transforms, band and (for start='rest') the samples."""

    def __init__(self, t, u, U, Y, w, start):
        self.t, self.u, self.U, self.Y, self.w = t, u, U, Y, w
        self.s = 1j * w
        self.T = t[-1] - t[0]
        self.m = U.shape[1]
        self.start = start

    def columns(self, bs, derivative=False):
        """Model columns for poles bs: the first m multiply a_j, the rest are nuisance.

        With ``derivative=True`` also ``dC`` (F, m) and ``dN`` (m, F, n_nuisance): the
        derivative of column j with respect to b_j (no other column of the first m depends
        on b_j) and of the nuisance columns with respect to each b_j.
        """
        s, T, m = self.s, self.T, self.m
        bs = np.asarray(bs, dtype=float)
        sb = s[:, None] + bs[None, :]  # (F, m)
        den = s[:, None] * sb
        if self.start == "free":
            common = s * np.prod(sb, axis=1)  # s * prod(s + b_j)
            nuis = _transient_columns(s, T, m) / common[:, None]
            cols = self.U / den
            out = np.concatenate([cols, nuis], axis=1)
            if not derivative:
                return out
            return out, -cols / sb, -nuis[None] / sb.T[:, :, None]
        # start at rest: the end state follows from the model; only the initial level is free
        decay = np.exp(-s * T)[:, None]
        level = ((1 - np.exp(-s * T)) / s)[:, None]
        if not derivative:
            alpha, gamma = _impulse_terms(self.t, self.u, bs)
            ends = decay * (s[:, None] * alpha + gamma + bs * alpha)
            return np.concatenate([(self.U - ends) / den, level], axis=1)
        alpha, gamma, alpha_b, gamma_b = _impulse_terms(self.t, self.u, bs, derivative=True)
        ends = decay * (s[:, None] * alpha + gamma + bs * alpha)
        ends_b = decay * (s[:, None] * alpha_b + gamma_b + alpha + bs * alpha_b)
        cols = (self.U - ends) / den
        dcols = -ends_b / den - cols / sb
        return np.concatenate([cols, level], axis=1), dcols, np.zeros((m, s.size, 1), complex)

    def project(self, bs, weight, jacobian=False):
        """Variable projection at poles ``bs``: linear parameters, residual (and Jacobian).

        The linear parameters solve the weighted least-squares problem exactly (QR of the
        column-scaled, realified model matrix); the residual is its orthogonal complement.
        The Jacobian of the residual with respect to ``bs`` is Kaufman's form
        ``-P_perp (dA/db_j) theta``, whose product with the residual is the exact gradient
        of the projected cost (the dropped term is orthogonal to the residual), so a
        Gauss-Newton iteration with it converges to a true stationary point.
        """
        got = self.columns(bs, derivative=jacobian)
        cols = got[0] if jacobian else got
        A = _realify(cols * weight[:, None])
        y = _realify((self.Y * weight)[:, None])[:, 0]
        scale = np.linalg.norm(A, axis=0)
        scale[scale == 0] = 1.0
        Q, R = np.linalg.qr(A / scale)
        qy = Q.T @ y
        theta = linalg.solve_triangular(R, qy) / scale
        resid = y - Q @ qy
        if not jacobian:
            return theta, resid
        _, dcols, dnuis = got
        m = self.m
        # (dA/db_j) theta: column j of the model part, plus every nuisance column
        dv = dcols * theta[None, :m] + np.einsum("jfk,k->fj", dnuis, theta[m:])
        V_ = _realify(dv * weight[:, None])
        J = -(V_ - Q @ (Q.T @ V_))
        return theta, resid, J

    def solve(self, bs, weight):
        """Variable projection: best linear parameters for bs; returns (theta, residual)."""
        return self.project(bs, weight)

    def model(self, bs, theta):
        return self.columns(bs) @ theta


def _equation_error_start(s, T, U, Y):
    """Linear equation-error fit with one b shared by the row; returns (a (m,), b)."""
    m = U.shape[1]
    rhs = s**2 * Y
    weight = 1.0 / np.maximum(np.abs(rhs), 1e-12 * np.abs(rhs).max())
    cols = np.concatenate([U, -(s * Y)[:, None], _transient_columns(s, T, 1)], axis=1)
    theta, _ = _solve(cols * weight[:, None], rhs * weight)
    return theta[:m], theta[m]


#: Convergence of the output-error refinement: the Newton polish stops when its step in the
#: poles is below this, relative to ``|b| + w_c`` (``w_c`` the band's geometric centre).
POLE_STEP_RTOL = 1e-13


def _polish(row, weight, bs, lo, hi, max_iter=30):
    """Newton iterations on the exact gradient of the projected cost, from ``bs``.

    The gradient ``J^T r`` of :meth:`_Row.project` is exact; its Jacobian (the Hessian of the
    cost) is taken by central differences of that gradient, so each step is a Newton step up
    to the round-off of the difference, and the iteration converges to the stationary point
    itself (a Gauss-Newton or trust-region run that stops on a small change of the cost
    stops anywhere along a flat valley, and where it stops follows the round-off of the data).
    A step that raises the cost is halved; the poles stay within ``[lo, hi]``.

    Returns
    -------
    bs : ndarray
        The polished poles.
    converged : bool
        Whether the last Newton step was below :data:`POLE_STEP_RTOL` (relative to
        ``|b| + w_c``); False if the iteration stalled (a step that lowers neither cost nor
        gradient), met a Hessian that is not positive definite, or ran out of iterations.
    hessian : ndarray, shape (m, m)
        The cost's Hessian at the result (for the conditioning check).
    """
    scale = np.abs(bs) + float(np.sqrt(row.w[0] * row.w[-1]))

    def grad(b):
        _, r, J = row.project(b, weight, jacobian=True)
        return J.T @ r, 0.5 * float(r @ r)

    g, cost = grad(bs)
    H = np.eye(bs.size)
    converged = False
    for _ in range(max_iter):
        h = 1e-6 * scale
        cols = [(grad(bs + h[k] * e)[0] - grad(bs - h[k] * e)[0]) / (2 * h[k])
                for k, e in enumerate(np.eye(bs.size))]
        H = 0.5 * (np.stack(cols, axis=1) + np.stack(cols, axis=0))
        try:
            step = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            break
        if np.any(np.linalg.eigvalsh(H) <= 0):
            break
        if np.all(np.abs(step) <= POLE_STEP_RTOL * scale):
            # the Newton step is below the tolerance: a stationary point to that accuracy
            converged = True
            bs = np.clip(bs + step, lo, hi)
            break
        # near the minimum the cost changes by less than its own round-off, so a step is
        # judged by the gradient it leads to (Newton on the stationarity condition) and, far
        # from it, also by the cost
        for _ in range(30):
            trial = np.clip(bs + step, lo, hi)
            g_t, cost_t = grad(trial)
            if np.linalg.norm(g_t) < np.linalg.norm(g) and cost_t <= cost + 1e-12 * abs(cost):
                break
            step = step / 2
        else:
            break
        bs, g, cost = trial, g_t, cost_t
    return bs, converged, H


def _fit_row(row):
    """Fit one output row Y = sum_j a_j U_j / (s (s + b_j)) + transient; returns (a, b)."""
    _, b0 = _equation_error_start(row.s, row.T, row.U, row.Y)
    b_init = np.full(row.m, b0)
    # weight from the stage-1 model output, with a floor so weak frequencies do not dominate
    theta0, _ = row.solve(b_init, np.ones_like(row.w))
    mag = np.abs(row.model(b_init, theta0))
    weight = 1.0 / np.maximum(mag, 1e-3 * mag.max())
    # b is scaled by the band's geometric-centre frequency so the optimiser sees O(1) steps
    # |b| is kept below the top of the band: a pole beyond it is not identifiable there and
    # a/(s(s+b)) would degenerate into the integrator (a/b)/s
    wc = float(np.sqrt(row.w[0] * row.w[-1]))
    lim = row.w[-1] / wc

    def fun(z):
        return row.project(z * wc, weight)[1]

    def jac(z):
        return row.project(z * wc, weight, jacobian=True)[2] * wc

    sol = optimize.least_squares(
        fun, np.clip(b_init / wc, -0.99 * lim, 0.99 * lim), jac=jac,
        bounds=(-lim, lim), method="trf", x_scale=1.0, xtol=1e-15, ftol=1e-15, gtol=1e-15,
    )
    bs, converged, _ = _polish(row, weight, sol.x * wc, -lim * wc, lim * wc)
    theta, _ = row.solve(bs, weight)
    return theta[: row.m], bs, {"converged": bool(converged),
                                "mode_growth": mode_growth(bs, row.T)}


def mode_growth(b, T):
    """Factor by which the fastest unstable mode ``exp(-b t)`` of poles ``b`` grows over ``T``.

    An output-error fit from rest simulates the model over the record: with a pole
    ``b < 0`` its output is a difference of terms this much larger than itself, so round-off
    in the record (and in the transforms) is amplified by about this factor.

    Parameters
    ----------
    b : array_like
        Poles ``b`` in rad/s of ``a/(s(s+b))`` (negative: unstable).
    T : float
        Record length in s.

    Returns
    -------
    float
        ``exp(max(0, -min(b)) T)`` (1 for stable poles; capped at 1e300).
    """
    b = V.real_array(b, "b", what="poles b in rad/s")
    T = V.real(T, "T", positive=True, unit="(s)")
    return float(np.exp(min(690.0, max(0.0, -float(b.min())) * T)))


# ----------------------------------------------------------------------------- public fits
def _check_start(start):
    return V.choice(start, "start", ("free", "rest"))


def _mimo_model(model, name="model"):
    return V.instance(model, MimoIntegratorLag, name, "a MimoIntegratorLag")


def fit_integrator_lag(t, u, y, freqs=None, start="free"):
    """Fit ``y = a / (s (s + b)) u`` to one input and one output record.

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform, strictly increasing sample times in s.
    u : array_like, shape (N,)
        Input samples (e.g. gravity-compensated joint torque in N·m).  Not constant.
    y : array_like, shape (N,)
        Output samples (e.g. joint angle in rad).
    freqs : array_like, optional
        Fitting frequencies in rad/s (> 0); default :func:`~qftlab.arm.records.default_frequencies`.
    start : {"free", "rest"}
        ``"free"``: initial and final values and rates are unknown (fitted transient terms).
        ``"rest"``: the record starts at rest; only the initial level is fitted and the end
        state follows from the model (output-error fit, see the module docstring).

    Returns
    -------
    a : float
        High-frequency gain, output unit per input unit per s².
    b : float
        Pole in rad/s (negative values, an unstable lag, are returned as found).

    Raises
    ------
    ValueError
        For bad records (see :func:`~qftlab.arm.records.check_record`) or bad ``freqs``.

    Notes
    -----
    Finite-record transforms with fitted transient terms, equation-error start, then
    output-error refinement by variable projection (module docstring).  Noise-free data of an
    ``a/(s(s+b))`` plant are fitted to about 1e-6 relative when the band covers the input's
    energy; with measurement noise the accuracy of ``b`` degrades when ``b`` lies below the
    band (see the tests for measured tolerances).
    """
    t, u2, y2 = check_record(t, u, y, n_inputs=1, n_outputs=1)
    _check_start(start)
    w = default_frequencies(t, u2) if freqs is None else check_band(freqs)
    U = finite_fourier(t, u2, w)
    Y = finite_fourier(t, y2[:, 0], w)
    a, b, info = _fit_row(_Row(t, u2, U, Y, w, _check_start(start)))
    if not info["converged"]:
        warnings.warn("fit_integrator_lag: the output-error refinement did not converge to "
                      f"POLE_STEP_RTOL={POLE_STEP_RTOL:g}; the pole b={b[0]:.6g} rad/s is not "
                      "a stationary point of the fit", RuntimeWarning, stacklevel=2)
    return float(a[0]), float(b[0])


def input_condition_number(t, u, freqs=None):
    """Condition number of the two-input regression over the fitting band.

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform sample times in s.
    u : array_like, shape (N, 2)
        The two inputs.
    freqs : array_like, optional
        Frequencies in rad/s; default :func:`~qftlab.arm.records.default_frequencies`.

    Returns
    -------
    float
        2-norm condition number of the matrix whose columns are ``U_1(w)`` and ``U_2(w)``,
        each scaled to unit norm (stacked real/imaginary parts).  1 means orthogonal inputs;
        it grows without bound as the inputs approach proportionality (then the two elements
        of a row cannot be told apart).
    """
    t = V.real_array(t, "t", ndim=1, what="uniform sample times in s")
    u = V.real_array(u, "u", what="the two inputs, shape (N, 2)")
    if u.shape != (t.size, 2):
        raise ValueError(f"u must have shape ({t.size}, 2) (one row per time of t), got {u.shape}")
    w = default_frequencies(t, u) if freqs is None else check_band(freqs)
    U = finite_fourier(t, u, w)
    A = _realify(U)
    A = A / np.linalg.norm(A, axis=0)
    return float(np.linalg.cond(A))


@dataclass(frozen=True)
class MimoIntegratorLag:
    """A 2 × 2 plant with elements ``P_ij = a_ij / (s (s + b_ij))``.

    Attributes
    ----------
    a : ndarray, shape (2, 2)
        Gains ``a_ij`` (output i in rad per input j in N·m, per s²).
    b : ndarray, shape (2, 2)
        Poles ``b_ij`` in rad/s.
    diagnostics : dict, optional
        Set by :func:`fit_mimo_integrator_lag`, one entry per output row:
        ``"converged"`` (bool (2,), the refinement reached :data:`POLE_STEP_RTOL`) and
        ``"mode_growth"`` (float (2,), :func:`mode_growth` of the row's poles over the
        record: the factor by which round-off in the record is amplified in that row's fit).
        Not part of equality.
    """

    a: np.ndarray
    b: np.ndarray
    diagnostics: dict | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        for name in ("a", "b"):
            arr = np.array(V.as_array(getattr(self, name), name, float, "a 2 x 2 array"))
            if arr.shape != (2, 2):
                raise ValueError(f"{name} must be a 2 x 2 array (rows: outputs, columns: inputs), "
                                 f"got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or infinite values")
            object.__setattr__(self, name, arr)

    def element(self, i, j):
        """``P_ij`` (0-based indices) as a ``control.TransferFunction``."""
        i, j = V.integer(i, "i"), V.integer(j, "j")
        if not (0 <= i < 2 and 0 <= j < 2):
            raise ValueError(f"i and j must be 0 or 1 (0-based element indices), got {i}, {j}")
        return control.tf([self.a[i, j]], [1.0, self.b[i, j], 0.0])

    def frequency_response(self, w):
        """Complex ``P(jw)`` of shape (F, 2, 2) at frequencies ``w`` in rad/s."""
        w = V.real_array(w, "w", nonempty=False, what="frequencies in rad/s")
        s = 1j * np.atleast_1d(w).ravel()[:, None, None]
        return self.a[None] / (s * (s + self.b[None]))

    def simulate(self, t, u, y0=(0.0, 0.0)):
        """Outputs (N, 2) for inputs ``u`` (N, 2), starting at rest at ``y0``.

        ``t`` must be uniform; ``u`` is linearly interpolated between samples and the four
        elements are simulated together by the exact discretisation of
        :func:`simulate_integrator_lag`.
        """
        t = V.real_array(t, "t", what="uniform sample times in s")
        u = V.real_array(u, "u", what="inputs, shape (N, 2)")
        y0 = V.real_array(y0, "y0", what="initial outputs (2,)")
        if u.shape != (t.size, 2):
            raise ValueError(f"u must have shape ({t.size}, 2), one column per input, "
                             f"got {u.shape}")
        if y0.shape not in ((), (2,)):
            raise ValueError(f"y0 must be two initial outputs, got shape {y0.shape}")
        h = _uniform_step(t)
        A = np.zeros((4, 2, 2))
        A[:, 0, 1] = 1.0
        A[:, 1, 1] = -self.b.ravel()
        B = np.zeros((4, 2, 1))
        B[:, 1, 0] = self.a.ravel()
        w = u[:, [0, 1, 0, 1]].T[:, :, None]  # element (i, j) is driven by input j
        x = _simulate_lti(A, B, h, w, np.zeros((4, 2)))[:, :, 0]  # (4, N)
        return np.asarray(y0, dtype=float) + np.stack([x[0] + x[1], x[2] + x[3]], axis=1)

    def table(self):
        """DataFrame with columns element, a, b for P11, P12, P21, P22."""
        return pd.DataFrame(
            [(name, self.a[i, j], self.b[i, j]) for name, i, j in _ELEMENTS],
            columns=["element", "a", "b"],
        )


def fit_mimo_integrator_lag(t, u, y, freqs=None, max_condition=30.0, start="free"):
    """Fit a 2 × 2 plant, each output explained by both inputs, every element a/(s(s+b)).

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform, strictly increasing sample times in s.
    u : array_like, shape (N, 2)
        The two inputs (e.g. gravity-compensated torques of joints 1 and 2, N·m).
    y : array_like, shape (N, 2)
        The two outputs (e.g. joint angles, rad).
    freqs : array_like, optional
        Fitting frequencies in rad/s; default
        :func:`~qftlab.arm.records.default_frequencies` of ``u``.
    max_condition : float
        Largest accepted :func:`input_condition_number`.  Above it the two inputs are too
        close to proportional over the band for ``P_i1`` and ``P_i2`` to be separated.
    start : {"free", "rest"}
        As in :func:`fit_integrator_lag`.

    Returns
    -------
    MimoIntegratorLag
        The fitted ``a`` and ``b`` (2 × 2 each).

    Raises
    ------
    ValueError
        For bad records or ``freqs``, or when the input condition number exceeds
        ``max_condition`` (the message gives the value).

    Notes
    -----
    Each row ``Y_i = a_i1 U_1/(s(s+b_i1)) + a_i2 U_2/(s(s+b_i2)) + transient`` is fitted on
    its own: a linear start with ``b_i1 = b_i2``, then variable projection over
    ``(b_i1, b_i2)``.  Well-posedness rests on the two inputs being linearly independent over
    the band, which the condition-number check enforces.  A single record can only identify
    the four elements if the response of the two paths of a row differ in the data; with
    ``b_i1`` close to ``b_i2`` the poles are less well determined than the gains.
    """
    t, u2, y2 = check_record(t, u, y, n_inputs=2, n_outputs=2)
    start = _check_start(start)
    max_condition = V.real(max_condition, "max_condition", positive=True, allow_inf=True)
    w = default_frequencies(t, u2) if freqs is None else check_band(freqs)
    kappa = input_condition_number(t, u2, w)
    if kappa > max_condition:
        raise ValueError(
            f"the two inputs are nearly proportional over the band (condition number "
            f"{kappa:.3g} > max_condition={max_condition:g}); excite the joints with "
            "different time profiles"
        )
    U = finite_fourier(t, u2, w)
    Y = finite_fourier(t, y2, w)
    a = np.empty((2, 2))
    b = np.empty((2, 2))
    info = []
    for i in range(2):
        a[i], b[i], row_info = _fit_row(_Row(t, u2, U, Y[:, i], w, start))
        info.append(row_info)
    diagnostics = {key: np.array([r[key] for r in info]) for key in ("converged", "mode_growth")}
    return MimoIntegratorLag(a=a, b=b, diagnostics=diagnostics)


# ----------------------------------------------------------------------------- simulation, quality
def simulate_integrator_lag(t, u, a, b, y0=0.0, yd0=0.0):
    """Response of ``a / (s (s + b))`` to a sampled input.

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform, strictly increasing sample times in s.
    u : array_like, shape (N,)
        Input samples, linearly interpolated between samples.
    a, b : float
        Element parameters (``b`` in rad/s, any sign).
    y0, yd0 : float
        Initial output and its rate.

    Returns
    -------
    ndarray, shape (N,)
        Output samples: the exact solution for the interpolated input (first-order-hold
        discretisation, evaluated without a loop over samples).

    Raises
    ------
    ValueError
        If ``t`` is not uniform and increasing or ``u`` does not have one sample per time.
    """
    t = V.as_array(t, "t", float, "sample times in s")
    u = V.as_array(u, "u", float, "input samples")
    a, b, y0, yd0 = (V.real(v, k) for k, v in (("a", a), ("b", b), ("y0", y0), ("yd0", yd0)))
    if u.shape != t.shape:
        raise ValueError(f"u must have one sample per time ({t.size}), got shape {u.shape}")
    h = _uniform_step(t)
    A = np.array([[[0.0, 1.0], [0.0, -float(b)]]])
    B = np.array([[[0.0], [float(a)]]])
    x = _simulate_lti(A, B, h, u[None, :, None], np.array([[float(y0), float(yd0)]]))
    return x[0, :, 0]


def fit_percent(y, yhat):
    """Fit in percent, ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``.

    Parameters
    ----------
    y : array_like, shape (N,)
        Measured (here: nonlinear) output.
    yhat : array_like, shape (N,)
        Model output.

    Returns
    -------
    float
        100 for a perfect fit, 0 for a model no better than the mean, negative for worse.

    Raises
    ------
    ValueError
        If the shapes differ or ``y`` is constant.
    """
    y = V.as_array(y, "y", float, "measured samples")
    yhat = V.as_array(yhat, "yhat", float, "model samples")
    if y.shape != yhat.shape:
        raise ValueError(f"y and yhat must have the same shape, got {y.shape} and {yhat.shape}")
    spread = np.linalg.norm(y - y.mean())
    if spread == 0:
        raise ValueError("y is constant; the fit percent is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / spread))


def integrator_lag_response(w, a, b):
    """Complex ``a / (jw (jw + b))`` at frequencies ``w`` in rad/s (broadcasts over a, b)."""
    s = 1j * V.as_array(w, "w", float, "frequencies in rad/s")
    a = V.as_array(a, "a", float, "gains a")
    b = V.as_array(b, "b", float, "poles b in rad/s")
    return a / (s * (s + b))


def response_fit_percent(G, G_hat):
    """Frequency-response fit in percent, ``100 (1 - rms(|G - G_hat| / |G|))``.

    Parameters
    ----------
    G, G_hat : array_like, complex, shape (F,)
        Reference and approximating frequency responses at the same frequencies.

    Returns
    -------
    float
        100 for identical responses; each frequency counts by its relative error.
    """
    G = V.as_array(G, "G", complex, "a complex frequency response")
    G_hat = V.as_array(G_hat, "G_hat", complex, "a complex frequency response")
    if G.shape != G_hat.shape:
        raise ValueError(f"G and G_hat must have the same shape, got {G.shape} and {G_hat.shape}")
    rel = np.abs(G - G_hat) / np.abs(G)
    return float(100.0 * (1.0 - np.sqrt(np.mean(rel**2))))


def fit_frequency_response(w, G):
    """Fit ``a / (s (s + b))`` to a frequency response by relative least squares.

    Parameters
    ----------
    w : array_like, shape (F,)
        Frequencies in rad/s (> 0).
    G : array_like, complex, shape (F,)
        Frequency response at ``w``.

    Returns
    -------
    a, b : float
        Minimisers of ``sum |(a - b s G - s^2 G) / (s^2 G)|^2``, i.e. the relative error of
        ``1/G`` against ``s (s + b) / a`` (linear in ``a`` and ``b``).
    """
    w = check_band(w, "w")
    G = V.complex_array(G, "G", what="a complex frequency response").ravel()
    if G.shape != w.shape:
        raise ValueError(f"G must have one value per frequency of w ({w.size}), got {G.size}")
    s = 1j * w
    rhs = s**2 * G
    weight = 1.0 / np.abs(rhs)
    cols = np.stack([np.ones_like(s), -s * G], axis=1)
    theta, _ = _solve(cols * weight[:, None], rhs * weight)
    return float(theta[0]), float(theta[1])


def equivalent_diagonal_response(model, w):
    """Equivalent diagonal plants ``q_ii = 1 / [P^-1]_ii`` of a 2 × 2 plant.

    Parameters
    ----------
    model : MimoIntegratorLag
        The 2 × 2 plant.
    w : array_like, shape (F,)
        Frequencies in rad/s.

    Returns
    -------
    q11, q22 : ndarray, complex, shape (F,)
        ``q11 = P11 - P12 P21 / P22`` and ``q22 = P22 - P12 P21 / P11`` (Sec. 3 of the paper:
        the plant each loop sees when the other loop's coupling is treated as disturbance).
    """
    P = _mimo_model(model).frequency_response(w)
    det = P[:, 0, 0] * P[:, 1, 1] - P[:, 0, 1] * P[:, 1, 0]
    return det / P[:, 1, 1], det / P[:, 0, 0]


def equivalent_diagonal_fit(model, w):
    """``(a, b)`` of an ``a/(s(s+b))`` approximation of ``q11`` and ``q22`` over a band.

    ``q_ii`` of a 2 × 2 integrator-lag plant is of higher order in general; this fits its
    frequency response on ``w`` with :func:`fit_frequency_response`.

    Parameters
    ----------
    model : MimoIntegratorLag
        The 2 × 2 plant.
    w : array_like, shape (F,)
        Frequencies in rad/s.

    Returns
    -------
    dict
        ``{"q11": (a, b, fit), "q22": (a, b, fit)}`` with ``fit`` the
        :func:`response_fit_percent` of the approximation against ``q_ii`` on ``w``.
    """
    _mimo_model(model)
    w = check_band(w, "w")
    out = {}
    for name, q in zip(("q11", "q22"), equivalent_diagonal_response(model, w), strict=True):
        a, b = fit_frequency_response(w, q)
        out[name] = (a, b, response_fit_percent(q, integrator_lag_response(w, a, b)))
    return out

"""Linear analysis of a controller over an uncertain plant family.

The bounds of :mod:`qftlab.bounds` are necessary conditions at a few design frequencies, for
the nominal loop. This module checks a finished design directly, over every sampled member
and on any frequency grid:

* :func:`family_loops` and :func:`worst_case` evaluate a specification of :mod:`qftlab.specs`
  over the family on a dense grid (frequencies × members in one numpy expression) and give,
  per frequency, the worst member and its value against the limit; :func:`peak` reduces that
  to the single worst frequency.
* :func:`closed_loop_poles` computes the closed-loop poles of every member at once, from
  polynomial plant coefficients and the controller, by the eigenvalues of a batch of
  companion matrices; :func:`stability_summary` reports the worst real part and its member.
  Bounds alone never prove closed-loop stability; this does, member by member.
* :func:`crossover_frequencies` finds where each member's ``|L(jw)|`` crosses 1.
* :func:`step_metrics` measures overshoot and settling time of a step response.
* :func:`shift_to_margin` moves a loop to a given margin against its bounds, to check that
  the bounds are sharp (neither too loose nor too conservative).

Frequencies are in rad/s, times in s. Nothing here knows the robot arm.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np
import pandas as pd

from .plant import ParameterSamples, ParametricPlant, check_frequencies
from .specs import Spec, Tracking

__all__ = [
    "characteristic_roots",
    "closed_loop_poles",
    "crossover_frequencies",
    "family_loops",
    "peak",
    "polynomial_family",
    "shift_to_margin",
    "stability_summary",
    "step_metrics",
    "worst_case",
]


# ---------------------------------------------------------------------- helpers
def _controller_response(controller, omega: np.ndarray) -> np.ndarray:
    if isinstance(controller, control.LTI):
        if controller.ninputs != 1 or controller.noutputs != 1:
            raise TypeError("controller must be a SISO control.TransferFunction")
        return np.asarray(controller(1j * omega), dtype=complex).ravel()
    if callable(controller):
        return np.broadcast_to(np.asarray(controller(1j * omega), dtype=complex),
                               omega.shape).copy()
    raise TypeError(
        "controller must be a SISO control.TransferFunction or a callable G(s) "
        f"(s = 1j*omega), got {type(controller).__name__}"
    )


def _tf_coefficients(tf, name: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(tf, control.TransferFunction) or tf.ninputs != 1 or tf.noutputs != 1:
        raise TypeError(f"{name} must be a SISO control.TransferFunction")
    num, den = control.tfdata(tf)
    return (np.atleast_1d(np.squeeze(num[0][0])).astype(float),
            np.atleast_1d(np.squeeze(den[0][0])).astype(float))


def _as_batch(coeffs, name: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(coeffs, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise ValueError(
            f"{name} must be polynomial coefficients, highest power first: shape (k,) or "
            f"(n_members, k); got shape {np.shape(coeffs)}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite coefficients")
    if n is not None and arr.shape[0] not in (1, n):
        raise ValueError(f"{name} has {arr.shape[0]} rows; expected 1 or {n} (one per member)")
    return arr


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of polynomial batches ``(n, ka)`` and ``(n, kb)`` (highest first)."""
    n = max(a.shape[0], b.shape[0])
    out = np.zeros((n, a.shape[1] + b.shape[1] - 1))
    # loop over the (few) coefficients of a, vectorised over members
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise sum of polynomial batches, aligned at the constant term."""
    k = max(a.shape[1], b.shape[1])
    pa = np.pad(a, ((0, 0), (k - a.shape[1], 0)))
    pb = np.pad(b, ((0, 0), (k - b.shape[1], 0)))
    return pa + pb


# ---------------------------------------------------------------------- frequency domain
def family_loops(plant: ParametricPlant, samples: ParameterSamples, controller, omega):
    """Plant, controller and loop responses of every sampled member.

    Parameters
    ----------
    plant : ParametricPlant
    samples : ParameterSamples
        Members of the family (e.g. the template sampling).
    controller : control.TransferFunction or callable
        ``G(s)``, SISO.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    P : numpy.ndarray
        Complex ``(n_omega, n_members)``.
    G : numpy.ndarray
        Complex ``(n_omega,)``.
    L : numpy.ndarray
        ``G P``, complex ``(n_omega, n_members)``.
    """
    w = check_frequencies(omega)
    P = plant.freqresp(w, samples)
    G = _controller_response(controller, w)
    return P, G, G[:, None] * P


def worst_case(spec: Spec, plant, samples, controller, omega) -> pd.DataFrame:
    """The worst member of the family, per frequency, for one specification.

    Parameters
    ----------
    spec : qftlab.specs.Spec
        Any specification; its limit must be defined at every ``omega`` (a tabulated limit
        is interpolated between its frequencies and undefined outside them).
    plant : ParametricPlant or array_like
        The family, or its complex responses at ``omega``, ``(n_omega, n_members)`` (e.g.
        the equivalent plants of :func:`qftlab.mimo.equivalent_plants`).
    samples : ParameterSamples, pandas.DataFrame or None
        The members (required with a ``ParametricPlant``); with responses, optionally one
        row of parameters per member, to report the worst member's.
    controller : control.TransferFunction or callable
        ``G(s)``, SISO.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    pandas.DataFrame
        One row per frequency: ``omega``; ``worst``, the largest ``|closed-loop function|``
        over the members (for :class:`~qftlab.specs.Tracking` the spread
        ``max|T|/min|T|``, absolute); ``limit`` (NaN where the spec does not apply);
        ``ratio = worst/limit`` (above 1: violated); ``member``, the index of the worst
        sample (for tracking, the member of largest ``|T|``), and that member's parameters.
    """
    if not isinstance(spec, Spec):
        raise TypeError(f"spec must be a qftlab.specs.Spec, got {type(spec).__name__}")
    w = check_frequencies(omega)
    if isinstance(plant, ParametricPlant):
        if not isinstance(samples, ParameterSamples):
            raise TypeError("samples must be ParameterSamples when plant is a ParametricPlant")
        P, G, L = family_loops(plant, samples, controller, w)
        params = {k: np.asarray(v, dtype=float) for k, v in samples.values.items()}
    else:
        P = np.asarray(plant, dtype=complex)
        if P.ndim != 2 or P.shape[0] != w.size or P.shape[1] == 0:
            raise ValueError(
                f"plant responses must have shape (n_omega={w.size}, n_members); got {P.shape}"
            )
        G = _controller_response(controller, w)
        L = G[:, None] * P
        if samples is None:
            params = {}
        elif isinstance(samples, ParameterSamples):
            params = {k: np.asarray(v) for k, v in samples.values.items()}
        elif isinstance(samples, pd.DataFrame):
            params = {k: samples[k].to_numpy() for k in samples.columns}
        else:
            raise TypeError("samples must be ParameterSamples, a DataFrame or None")
        if any(len(v) != P.shape[1] for v in params.values()):
            raise ValueError(f"samples must give one row per member ({P.shape[1]})")
    if isinstance(spec, Tracking):
        worst = spec.evaluate(L)
        member = np.argmax(np.abs(L / (1.0 + L)), axis=1)
    else:
        val = spec.evaluate(L, P, G)
        member = np.argmax(val, axis=1)
        worst = val[np.arange(w.size), member]
    lim = np.where(spec.active(w), spec.limit(w), np.nan)
    out = pd.DataFrame({"omega": w, "worst": worst, "limit": lim, "ratio": worst / lim,
                        "member": member})
    for k, v in params.items():
        out[k] = v[member]
    return out


def peak(table: pd.DataFrame, column: str = "ratio") -> pd.Series:
    """The row of a :func:`worst_case` table where ``column`` is largest (NaN ignored)."""
    if column not in table:
        raise ValueError(f"column must be one of {list(table.columns)}, got {column!r}")
    vals = table[column].to_numpy(dtype=float)
    if not np.any(np.isfinite(vals)):
        raise ValueError(f"column {column!r} has no finite value: the spec applies nowhere")
    return table.iloc[int(np.nanargmax(vals))]


def crossover_frequencies(omega, L) -> np.ndarray:
    """Gain-crossover frequency of each member: where ``|L(jw)|`` last falls through 1.

    Parameters
    ----------
    omega : array_like
        Strictly increasing frequencies, rad/s, ``(n_omega,)``; dense enough to resolve
        the crossings.
    L : array_like
        Complex or magnitude loop responses ``(n_omega, n_members)``.

    Returns
    -------
    numpy.ndarray
        ``(n_members,)`` in rad/s, interpolated linearly in log-log coordinates between the
        two grid frequencies around the highest downward crossing; NaN for a member whose
        ``|L|`` never crosses 1 downward on the grid.
    """
    w = check_frequencies(omega, increasing=True)
    mag = np.abs(np.asarray(L))
    if mag.ndim == 1:
        mag = mag[:, None]
    if mag.shape[0] != w.size:
        raise ValueError(f"L must have shape (n_omega={w.size}, n_members), got {mag.shape}")
    with np.errstate(divide="ignore"):
        lm = np.log(mag)
    down = (lm[:-1] >= 0) & (lm[1:] < 0)
    has = down.any(axis=0)
    # the last downward crossing: reverse the frequency axis for argmax
    k = down.shape[0] - 1 - np.argmax(down[::-1], axis=0)
    cols = np.arange(mag.shape[1])
    l0, l1 = lm[k, cols], lm[k + 1, cols]
    lw = np.log(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = l0 / (l0 - l1)
    wc = np.exp(lw[k] + t * (lw[k + 1] - lw[k]))
    return np.where(has, wc, np.nan)


# ---------------------------------------------------------------------- closed-loop poles
def polynomial_family(builder: Callable, samples: ParameterSamples):
    """Numerator and denominator coefficients of every member of a rational family.

    Parameters
    ----------
    builder : callable
        ``builder(**params) -> (num, den)``: two sequences of coefficients, highest power
        first, each coefficient a number or an array that broadcasts over the members, e.g.
        ``lambda a, b: ([a], [1, b, 0])`` for ``a/(s(s+b))``.
    samples : ParameterSamples

    Returns
    -------
    num, den : numpy.ndarray
        ``(n_members, k_num)`` and ``(n_members, k_den)``.
    """
    n = len(samples)
    params = {k: np.asarray(v, dtype=float) for k, v in samples.values.items()}
    try:
        num, den = builder(**params)
    except TypeError as exc:
        raise ValueError(
            f"builder must accept the parameters {list(params)} by name and return (num, den)"
        ) from exc

    def stack(coeffs, label):
        cols = [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in coeffs]
        if not cols:
            raise ValueError(f"builder returned an empty {label} polynomial")
        return np.column_stack(cols)

    return stack(num, "numerator"), stack(den, "denominator")


def characteristic_roots(char) -> np.ndarray:
    """Roots of a batch of polynomials, by companion-matrix eigenvalues.

    Parameters
    ----------
    char : array_like
        ``(n, k)`` coefficients, highest power first, with a non-zero leading coefficient
        in every row (all rows have the same degree ``k − 1 >= 1``).

    Returns
    -------
    numpy.ndarray
        Complex ``(n, k − 1)``, the roots of each row (in no particular order).
    """
    c = _as_batch(char, "char")
    lead = c[:, 0]
    scale = np.abs(c).max(axis=1)
    if np.any(np.abs(lead) <= 1e-14 * scale):
        i = int(np.nonzero(np.abs(lead) <= 1e-14 * scale)[0][0])
        raise ValueError(
            f"characteristic polynomial of member {i} has a zero leading coefficient (its "
            "degree drops: an improper loop or a cancelled term); drop leading zeros or "
            "give that member separately"
        )
    deg = c.shape[1] - 1
    if deg < 1:
        raise ValueError("char must have degree >= 1 (at least two coefficients)")
    monic = c[:, 1:] / lead[:, None]
    comp = np.zeros((c.shape[0], deg, deg))
    comp[:, 0, :] = -monic
    if deg > 1:
        idx = np.arange(deg - 1)
        comp[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(comp)


def closed_loop_poles(plant_num, plant_den, controller) -> np.ndarray:
    """Closed-loop poles of the unity-feedback loops ``G P_k`` of every member.

    The characteristic polynomial of member ``k`` is ``den_G·den_k + num_G·num_k``; its roots
    are computed for all members at once (:func:`characteristic_roots`).

    Parameters
    ----------
    plant_num, plant_den : array_like
        Plant coefficients, highest power first, ``(n_members, k)`` or ``(k,)`` (shared), e.g.
        from :func:`polynomial_family`.
    controller : control.TransferFunction or tuple
        SISO ``G(s)``, or ``(num, den)`` coefficient arrays (``(k,)`` or per member).

    Returns
    -------
    numpy.ndarray
        Complex ``(n_members, degree)``.
    """
    n = max(_as_batch(plant_num, "plant_num").shape[0], _as_batch(plant_den, "plant_den").shape[0])
    num = _as_batch(plant_num, "plant_num", n)
    den = _as_batch(plant_den, "plant_den", n)
    if isinstance(controller, tuple):
        if len(controller) != 2:
            raise ValueError("controller as a tuple must be (num, den)")
        cn = _as_batch(controller[0], "controller num", n)
        cd = _as_batch(controller[1], "controller den", n)
    else:
        cn, cd = (x[None, :] for x in _tf_coefficients(controller, "controller"))
    char = _polyadd(_polymul(cd, den), _polymul(cn, num))
    # strip leading columns that vanish for every member (e.g. a strictly proper product)
    scale = np.abs(char).max(axis=1, keepdims=True)
    zero_col = np.all(np.abs(char) <= 1e-14 * scale, axis=0)
    first = int(np.argmax(~zero_col)) if (~zero_col).any() else char.shape[1]
    char = char[:, first:]
    if char.shape[0] == 1 and n > 1:
        char = np.repeat(char, n, axis=0)
    return characteristic_roots(char)


def stability_summary(poles, samples: ParameterSamples | None = None) -> dict:
    """Worst closed-loop pole over the family.

    Parameters
    ----------
    poles : array_like
        ``(n_members, degree)`` complex, from :func:`closed_loop_poles`.
    samples : ParameterSamples, optional
        To report the worst member's parameters.

    Returns
    -------
    dict
        ``max_real_part`` (1/s) and the ``worst_pole``; ``member`` (index) and its
        parameters; ``n_members``; ``n_unstable``, the members with a pole of real part
        ``>= 0``; ``stable``: every member's poles lie in the open left half-plane.
    """
    p = np.asarray(poles, dtype=complex)
    if p.ndim != 2 or p.size == 0:
        raise ValueError("poles must be a non-empty (n_members, degree) array")
    re = p.real.max(axis=1)
    k = int(np.argmax(re))
    j = int(np.argmax(p[k].real))
    out = {
        "max_real_part": float(re[k]),
        "worst_pole": complex(p[k, j]),
        "member": k,
        "n_members": int(p.shape[0]),
        "n_unstable": int(np.count_nonzero(re >= 0)),
        "stable": bool(np.all(re < 0)),
    }
    if samples is not None:
        if len(samples) != p.shape[0]:
            raise ValueError(f"samples has {len(samples)} members, poles {p.shape[0]}")
        out["parameters"] = {name: float(v[k]) for name, v in samples.values.items()}
    return out


# ---------------------------------------------------------------------- time domain
def step_metrics(tf, t_end: float, n: int = 20001, band: float = 0.02) -> dict:
    """Overshoot and settling time of a SISO step response (simulated, not analytic).

    Parameters
    ----------
    tf : control.TransferFunction
        Stable SISO system with non-zero DC gain.
    t_end : float
        Simulated horizon in s; must be long enough to contain the settling.
    n : int
        Number of time samples.
    band : float
        Settling band as a fraction of the final (DC) value.

    Returns
    -------
    dict
        ``dc_gain``; ``overshoot`` (fraction of the DC gain, 0 if the response never exceeds
        it); ``peak_time`` (s); ``settling_time`` (s): the last time the response is outside
        ``dc·(1 ± band)``, linearly interpolated between samples.
    """
    _tf_coefficients(tf, "tf")
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be positive seconds, got {t_end!r}")
    if not 0 < band < 1:
        raise ValueError("band must be a fraction in (0, 1), e.g. 0.02 for 2 %")
    dc = float(np.real(control.dcgain(tf)))
    if not np.isfinite(dc) or dc == 0:
        raise ValueError("tf must have a finite, non-zero DC gain")
    t = np.linspace(0.0, float(t_end), int(n))
    y = np.asarray(control.step_response(tf, T=t).outputs, dtype=float).ravel() / dc
    k = int(np.argmax(y))
    err = np.abs(y - 1.0) - band
    outside = np.nonzero(err > 0)[0]
    if outside.size and outside[-1] == t.size - 1:
        raise ValueError(f"the step has not settled by t_end={t_end} s; simulate longer")
    if outside.size == 0:
        ts = 0.0
    else:
        i = int(outside[-1])
        ts = float(t[i] + (t[i + 1] - t[i]) * err[i] / (err[i] - err[i + 1]))
    return {"dc_gain": dc, "overshoot": max(float(y[k] - 1.0), 0.0),
            "peak_time": float(t[k]), "settling_time": ts}


# ---------------------------------------------------------------------- bound sharpness
def shift_to_margin(bounds, L0, target_db: float) -> pd.DataFrame:
    """Gain shifts that move a nominal loop to a given margin, frequency by frequency.

    A check of the bounds themselves: a loop moved a little *inside* the forbidden set at a
    design frequency (``target_db < 0``) must violate the specification there, and a loop
    moved to a little *outside* (``target_db > 0``) must meet it. Verify both on the family
    by a computation independent of the bounds (e.g. brute force): the first fails if the
    bound is too conservative, the second if it is too loose.

    Parameters
    ----------
    bounds : qftlab.bounds.Bounds
    L0 : control.TransferFunction, callable or array_like
        Nominal loop (as for :func:`qftlab.bounds.check_loop`).
    target_db : float
        Margin to reach, dB: negative inside the forbidden set, positive outside.

    Returns
    -------
    pandas.DataFrame
        Per design frequency: ``omega``; ``margin_db`` of ``L0``; ``shift_db``, the constant
        gain change (dB) that moves ``L0(jw)`` vertically, with respect to the nearest edge
        of the forbidden set at its phase, to ``target_db`` (NaN where nothing is forbidden
        at that phase); ``shifted_margin_db``, the margin of the shifted loop (equal to
        ``target_db`` unless the forbidden interval, or the gap between two, is thinner
        than the move requires).
    """
    from .bounds import _loop_response, check_loop

    d = float(target_db)
    if not np.isfinite(d) or d == 0:
        raise ValueError(f"target_db must be a finite non-zero number of dB, got {target_db!r}")
    L = _loop_response(L0, bounds.omega)
    m = check_loop(bounds, L)["margin_db"].to_numpy()
    bounded = np.isfinite(m)
    size = np.where(bounded, m - d, 0.0)
    trials = []
    for sign in (-1.0, 1.0):
        shift = sign * size
        trials.append((shift, check_loop(bounds, L * 10.0 ** (shift / 20.0))["margin_db"]
                       .to_numpy()))
    (s_a, m_a), (s_b, m_b) = trials
    # toward the nearest edge is the direction that reaches the target
    take_a = np.abs(m_a - d) <= np.abs(m_b - d)
    return pd.DataFrame({
        "omega": bounds.omega,
        "margin_db": m,
        "shift_db": np.where(bounded, np.where(take_a, s_a, s_b), np.nan),
        "shifted_margin_db": np.where(bounded, np.where(take_a, m_a, m_b), np.nan),
    })

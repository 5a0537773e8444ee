"""Sampled input/output records: their check and their finite Fourier transforms.

The identification of :mod:`qftlab.arm.identify` works on the transforms of a record over a
fitting band. This module holds that first step, which knows nothing of the model fitted:

* :func:`check_record` — a record ``(t, u, y)`` checked (uniform, strictly increasing time,
  finite values, at least :data:`MIN_SAMPLES` samples, no constant input channel) and shaped
  ``(N,), (N, m), (N, p)``;
* :func:`finite_fourier` — ``X(w) = int_0^T x(t) exp(-jwt) dt`` of sampled signals by
  composite Simpson quadrature (error of order ``(w h)^4`` relative, ``h`` the sample
  interval);
* :func:`default_frequencies` — the default fitting band, where the input carries energy,
  never above a twentieth of the Nyquist frequency; :func:`check_band` checks a band given
  instead.

:func:`simpson_weights` are the quadrature weights (:mod:`qftlab.arm.identify` integrates
with them too).

Times are in s, frequencies in rad/s.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as V

__all__ = ["MIN_SAMPLES", "check_band", "check_record", "default_frequencies", "finite_fourier",
           "simpson_weights"]

#: Fewest samples accepted in a record.
MIN_SAMPLES = 64


# ----------------------------------------------------------------------------- validation
def check_record(t, u, y, *, n_inputs=None, n_outputs=None):
    """Validate a sampled record and return it as float arrays.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in s; strictly increasing and uniformly spaced (relative spread of the
        steps below 1e-6).
    u : array_like, shape (N,) or (N, m)
        Input samples (e.g. torque in N·m).  No input channel may be constant.
    y : array_like, shape (N,) or (N, p)
        Output samples (e.g. joint angle in rad).
    n_inputs, n_outputs : int, optional
        Required number of columns of ``u`` and ``y`` (1 means a 1-D array is expected).

    Returns
    -------
    t, u, y : ndarray
        ``t`` of shape (N,), ``u`` of shape (N, m), ``y`` of shape (N, p).

    Raises
    ------
    ValueError
        For mismatched lengths, non-finite values, fewer than :data:`MIN_SAMPLES` samples,
        non-increasing or non-uniform time, a constant input or a wrong number of channels.
    """
    t = V.as_array(t, "t", float, "sample times in s")
    u = V.as_array(u, "u", float, "input samples")
    y = V.as_array(y, "y", float, "output samples")
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of sample times, got shape {t.shape}")
    for name, arr in (("u", u), ("y", y)):
        if arr.ndim not in (1, 2):
            raise ValueError(f"{name} must have shape (N,) or (N, channels), got {arr.shape}")
        if arr.shape[0] != t.shape[0]:
            raise ValueError(
                f"length mismatch: t has {t.shape[0]} samples but {name} has {arr.shape[0]}; "
                "pass one sample of every signal per time instant"
            )
    u2 = u.reshape(len(t), -1)
    y2 = y.reshape(len(t), -1)
    for name, arr, want in (("u", u2, n_inputs), ("y", y2, n_outputs)):
        if want is not None and arr.shape[1] != want:
            raise ValueError(f"{name} must have {want} channel(s), got {arr.shape[1]}")
    if len(t) < MIN_SAMPLES:
        raise ValueError(
            f"record too short: {len(t)} samples, at least {MIN_SAMPLES} are needed; "
            "sample faster or record longer"
        )
    for name, arr in (("t", t), ("u", u2), ("y", y2)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("t must be strictly increasing")
    h = (t[-1] - t[0]) / (len(t) - 1)
    if np.max(np.abs(dt - h)) > 1e-6 * h:
        raise ValueError(
            "t must be uniformly sampled (steps differ by more than 1e-6 relative); "
            "resample the record onto a uniform grid first"
        )
    scale = np.max(np.abs(u2), axis=0)
    const = np.ptp(u2, axis=0) <= 1e-12 * np.maximum(scale, 1e-300)
    if np.any(const):
        raise ValueError(
            f"input channel(s) {np.flatnonzero(const).tolist()} of u are constant; "
            "a constant input carries no information on the dynamics"
        )
    return t, u2, y2


def check_band(freqs, name="freqs"):
    """A fitting band: at least 4 finite, strictly positive frequencies in rad/s, as a 1-D
    float array (``name`` is the argument's name in the messages)."""
    w = V.as_array(freqs, name, float, "frequencies in rad/s").ravel()
    if w.size < 4:
        raise ValueError(f"{name} needs at least 4 frequencies in rad/s")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(f"{name} must be finite and strictly positive (rad/s)")
    return w


# ----------------------------------------------------------------------------- transforms
def simpson_weights(n, h):
    """Composite Simpson weights for ``n`` uniform samples (3/8 rule closes an even count).

    Parameters
    ----------
    n : int
        Number of samples: odd, or even and at least 4.
    h : float
        Sample interval, s.

    Returns
    -------
    ndarray, shape (n,)
        Weights ``w`` with ``sum(w * x)`` the integral of the sampled ``x`` over the record.
    """
    wts = np.zeros(n)
    m = n if n % 2 == 1 else n - 3
    wts[:m:2] += 2.0
    wts[1:m:2] += 4.0
    wts[0] -= 1.0
    wts[m - 1] -= 1.0
    wts *= h / 3.0
    if m != n:
        wts[m - 1 :] += 3.0 * h / 8.0 * np.array([1.0, 3.0, 3.0, 1.0])
    return wts


def finite_fourier(t, x, w):
    """Finite Fourier transform of sampled signals over the record.

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform sample times in s (the record starts at ``t[0]``, taken as time zero).
    x : array_like, shape (N,) or (N, k)
        Signal samples.
    w : array_like, shape (F,)
        Frequencies in rad/s.

    Returns
    -------
    X : ndarray, complex, shape (F,) or (F, k)
        ``int_0^T x(t) exp(-j w t) dt`` by composite Simpson quadrature (error of order
        ``(w h)^4`` relative, ``h`` the sample interval).
    """
    t = V.as_array(t, "t", float, "sample times in s")
    x = V.as_array(x, "x", float, "signal samples")
    w = V.as_array(w, "w", float, "frequencies in rad/s")
    if t.ndim != 1 or t.size < 2 or x.shape[:1] != t.shape:
        raise ValueError(f"t must be 1-D with >= 2 samples and x one row per time, got "
                         f"t {t.shape}, x {x.shape}")
    tau = t - t[0]
    h = tau[-1] / (len(tau) - 1)
    wts = simpson_weights(len(tau), h)
    kernel = np.exp(-1j * np.outer(w, tau))
    xw = x * (wts if x.ndim == 1 else wts[:, None])
    return kernel @ xw


def default_frequencies(t, u, n=160, rel_level=1e-3):
    """Default fitting band for a record: where the input carries energy.

    Parameters
    ----------
    t : array_like, shape (N,)
        Uniform sample times in s.
    u : array_like, shape (N,) or (N, m)
        Input samples.
    n : int
        Number of log-spaced frequencies returned.
    rel_level : float
        The band ends at the highest frequency at which the input transform (largest over
        the channels) still reaches ``rel_level`` times its peak.

    Returns
    -------
    w : ndarray, shape (n,)
        Log-spaced frequencies in rad/s from ``0.2 * 2 pi / T`` to that frequency, never above
        ``pi / (20 h)`` (a twentieth of the Nyquist frequency, where the quadrature of
        :func:`finite_fourier` is still accurate to about 1e-6).
    """
    t = V.as_array(t, "t", float, "sample times in s")
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of >= 2 sample times, got shape {t.shape}")
    n = V.integer(n, "n", minimum=2)
    if n > 10**6:
        raise ValueError(f"n must be at most 1e6 frequencies, got {n}")
    rel_level = V.real(rel_level, "rel_level", positive=True)
    T = t[-1] - t[0]
    h = T / (len(t) - 1)
    w_lo = 0.2 * 2.0 * np.pi / T
    w_cap = np.pi / (20.0 * h)
    trial = np.geomspace(w_lo, w_cap, 400)
    mag = np.abs(finite_fourier(t, np.asarray(u, dtype=float), trial))
    mag = mag.reshape(len(trial), -1).max(axis=1)
    above = np.flatnonzero(mag >= rel_level * mag.max())
    w_hi = trial[above[-1]] if above.size else w_cap
    w_hi = max(w_hi, 20.0 * w_lo)
    return np.geomspace(w_lo, min(w_hi, w_cap), n)

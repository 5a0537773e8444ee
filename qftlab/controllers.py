"""Controllers and prefilters of the paper (eq. 9–11) as small value objects.

* :class:`PID` — the ideal PID ``G(s) = kp + ki/s + kd s`` (eq. 9).
* :class:`LagLead` — the lag-lead compensator (eq. 10, in the reading of the paper notes)::

      G(s) = K a (s + 1/T1)(s + 1/T2) / ((s + a/T1)(s + 1/(a T2)))

  a lead pair (zero ``1/T1``, pole ``a/T1``) and a lag pair (zero ``1/T2``, pole
  ``1/(a T2)``). As ``a → ∞`` it tends to ``K T1 (s + 1/T1)(s + 1/T2)/s`` (eq. 11), the PID
  with ``kp = K (T1 + T2)/T2``, ``ki = K/T2``, ``kd = K T1`` (:meth:`LagLead.pid_limit`,
  and back with :meth:`PID.as_lag_lead`). One zero only gives the PI (``T1 = 0``: no lead
  pair) or the PD (``T2 = inf``: no lag pair).
* :class:`Prefilter` — ``F(s) = 1/((s/p1 + 1)(s/p2 + 1))``.
* :class:`Rational` — any rational controller (or prefilter) in factored form, and
  :class:`FilteredPID` — ``kp + ki/s + kd s/(tau s + 1)``: what the optimiser returns for
  the structures of :mod:`qftlab.structures` (which build these objects from searched shape
  parameters).

Each has a vectorised :meth:`freqresp` (``omega`` in rad/s → complex array of the same
shape), ``__call__(s)`` at complex ``s`` (so it can be passed wherever a loop function of
``s`` is accepted), :meth:`tf` (a ``control.TransferFunction``) and a JSON round trip
(:meth:`to_dict` / :func:`from_dict`).

:func:`as_controller` is the one reading of a controller argument in the engine: a
:class:`PID`, :class:`LagLead`, :class:`Prefilter`, SISO ``control.TransferFunction`` or
vectorised callable ``f(s)`` becomes a :class:`Controller` with a frequency response and,
when the object has one, its transfer function (a callable has none; where polynomials are
needed the error says so).

The ideal PID is improper (its derivative term grows without limit). No derivative filter
is needed to simulate it where the output's rate is a measured state: the derivative of the
tracking error ``e = r − y`` is then formed exactly as ``ṙ − ẏ`` (with ``ṙ`` from the
prefilter's state), never by differentiating a signal numerically.

Units: gains in the plant's input unit per output unit (``kp``; ``ki`` per s, ``kd``
times s; ``K`` as ``kp``), ``T1``, ``T2`` in s; poles ``p1``, ``p2`` in rad/s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control
import numpy as np

from . import _validate as V
from ._poly import tf_coefficients

__all__ = ["PID", "Controller", "FilteredPID", "LagLead", "Prefilter", "Rational",
           "as_controller", "from_dict"]


def _finite(name: str, value, *, positive=False, nonnegative=False, allow_inf=False) -> float:
    return V.real(value, name, positive=positive, nonnegative=nonnegative, allow_inf=allow_inf)


def _omega(omega) -> np.ndarray:
    w = V.real_array(omega, "omega", nonempty=False, what="frequencies in rad/s (numbers >= 0)")
    if np.any(w < 0):
        raise ValueError("omega must hold finite frequencies >= 0 (rad/s)")
    return w


@dataclass(frozen=True)
class PID:
    """Ideal PID ``G(s) = kp + ki/s + kd s`` (eq. 9).

    Parameters
    ----------
    kp : float
        Proportional gain (plant input per output unit), ``>= 0``.
    ki : float
        Integral gain (the same per s), ``>= 0``; 0 gives a PD.
    kd : float
        Derivative gain (the same times s), ``>= 0``; 0 gives a PI.

    Notes
    -----
    No derivative filter is needed in simulation when the output's rate is measured: the
    derivative of the error is then exact (module notes).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _finite(name, getattr(self, name), nonnegative=True))
        if self.kp == self.ki == self.kd == 0:
            raise ValueError("a PID needs at least one non-zero gain (kp, ki or kd)")

    @classmethod
    def pi(cls, kp: float, ki: float) -> PID:
        """The PI ``kp + ki/s`` (one zero, at ``ki/kp``, and the pole at the origin)."""
        return cls(kp, ki, 0.0)

    @classmethod
    def pd(cls, kp: float, kd: float) -> PID:
        """The PD ``kp + kd s`` (one zero, at ``kp/kd``, no integrator)."""
        return cls(kp, 0.0, kd)

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.kp + self.ki / s + self.kd * s

    def freqresp(self, omega) -> np.ndarray:
        """Complex response ``G(jω)``, same shape as ``omega`` (rad/s)."""
        return self(1j * _omega(omega))

    def tf(self) -> control.TransferFunction:
        """The controller as ``(kd s² + kp s + ki)/s`` (``kd s + kp`` for a PD)."""
        if self.ki == 0:
            return control.tf([self.kd, self.kp], [1.0])
        return control.tf([self.kd, self.kp, self.ki], [1.0, 0.0])

    @property
    def high_frequency_gain(self) -> float:
        """``lim |G(jω)|/ω = kd`` as ω → ∞ (the units of ``kd``)."""
        return self.kd

    def as_lag_lead(self, a: float = math.inf) -> LagLead:
        """The lag-lead whose eq. 11 limit is this PID (``a`` as given; default ``inf``).

        Inverts ``kp = K (T1 + T2)/T2``, ``ki = K/T2``, ``kd = K T1`` with the faster zero
        as the lead zero (``T1 <= T2``). A PI gives ``T1 = 0``, a PD ``T2 = inf``.

        Raises
        ------
        ValueError
            If the PID's zeros are complex (``kp² < 4 kd ki``): eq. 10 has real zeros only.
        """
        kp, ki, kd = self.kp, self.ki, self.kd
        if kd == 0 and ki == 0:
            return LagLead(kp, 0.0, math.inf, a)
        if kd == 0:  # PI: kp (s + ki/kp)/s
            return LagLead(kp, 0.0, kp / ki, a)
        if ki == 0:  # PD: kp + kd s = kp (T1 s + 1)
            if kp == 0:
                raise ValueError("a pure derivative kd·s has no lag-lead form (its zero is at 0)")
            return LagLead(kp, kd / kp, math.inf, a)
        disc = kp * kp - 4.0 * kd * ki
        if disc < 0:
            raise ValueError(
                f"the PID's zeros are complex (kp² = {kp * kp:.4g} < 4 kd ki = "
                f"{4 * kd * ki:.4g}); the lag-lead of eq. 10 has real zeros only"
            )
        r = math.sqrt(disc)
        # roots of kd s² + kp s + ki, computed without cancellation
        z_fast = (kp + r) / (2.0 * kd)
        z_slow = ki / (kd * z_fast)
        T1, T2 = 1.0 / z_fast, 1.0 / z_slow
        return LagLead(kd / T1, T1, T2, a)

    def to_dict(self) -> dict:
        return {"type": "PID", **asdict(self)}


@dataclass(frozen=True)
class LagLead:
    """Lag-lead compensator of eq. 10 and its PID limit (eq. 11).

    ``G(s) = K a (s + 1/T1)(s + 1/T2) / ((s + a/T1)(s + 1/(a T2)))``

    Parameters
    ----------
    K : float
        Gain (the units of ``kp``), ``> 0``; the low/mid-frequency gain between the lag and
        lead pairs.
    T1 : float
        Lead time constant (s), ``>= 0``; the lead zero is at ``1/T1`` rad/s, its pole at
        ``a/T1``. ``T1 = 0`` removes the lead pair (PI limit).
    T2 : float
        Lag time constant (s), ``> 0`` or ``inf``; the lag zero is at ``1/T2``, its pole
        at ``1/(a T2)``. ``T2 = inf`` removes the lag pair (PD limit).
    a : float
        Pole/zero separation, ``> 1`` or ``inf`` (``inf`` is the PID of eq. 11 itself).
    """

    K: float
    T1: float
    T2: float
    a: float = math.inf

    def __post_init__(self):
        object.__setattr__(self, "K", _finite("K", self.K, positive=True))
        object.__setattr__(self, "T1", _finite("T1", self.T1, nonnegative=True))
        object.__setattr__(self, "T2", _finite("T2", self.T2, positive=True, allow_inf=True))
        a = _finite("a", self.a, positive=True, allow_inf=True)
        if not a > 1:
            raise ValueError(f"a must be > 1 (pole beyond zero), got {self.a!r}")
        object.__setattr__(self, "a", a)

    @property
    def is_pid(self) -> bool:
        return math.isinf(self.a)

    def pid_limit(self) -> PID:
        """The ``a → ∞`` limit (eq. 11): ``kp = K (T1+T2)/T2``, ``ki = K/T2``, ``kd = K T1``."""
        K, T1, T2 = self.K, self.T1, self.T2
        if math.isinf(T2):
            return PID(K, 0.0, K * T1)
        return PID(K * (T1 + T2) / T2, K / T2, K * T1)

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        if self.is_pid:
            return self.pid_limit()(s)
        K, T1, T2, a = self.K, self.T1, self.T2, self.a
        with np.errstate(divide="ignore", invalid="ignore"):
            # written in time-constant form so that T1 = 0 and T2 = inf need no special case
            lead = (T1 * s + 1.0) / (T1 * s / a + 1.0)
            if math.isinf(T2):
                lag = np.ones_like(s)
            else:
                lag = a * (T2 * s + 1.0) / (a * T2 * s + 1.0)
        return K * lead * lag

    def freqresp(self, omega) -> np.ndarray:
        """Complex response ``G(jω)``, same shape as ``omega`` (rad/s)."""
        return self(1j * _omega(omega))

    def tf(self) -> control.TransferFunction:
        """``control.TransferFunction`` (the PID's, improper, when ``a = inf``)."""
        if self.is_pid:
            return self.pid_limit().tf()
        K, T1, T2, a = self.K, self.T1, self.T2, self.a
        num = [K * T1, K]
        den = [T1 / a, 1.0]
        if not math.isinf(T2):
            num = np.polymul(num, [a * T2, a])
            den = np.polymul(den, [a * T2, 1.0])
        return control.tf(np.trim_zeros(np.asarray(num, float), "f"),
                          np.trim_zeros(np.asarray(den, float), "f"))

    @property
    def high_frequency_gain(self) -> float:
        """``kd`` of the PID limit; for finite ``a`` the controller's gain tends to ``K a``."""
        return self.K * self.T1 if self.is_pid else self.K * self.a

    def to_dict(self) -> dict:
        return {"type": "LagLead", "K": self.K, "T1": self.T1,
                "T2": None if math.isinf(self.T2) else self.T2,
                "a": None if math.isinf(self.a) else self.a}


@dataclass(frozen=True)
class Prefilter:
    """Prefilter ``F(s) = 1/((s/p1 + 1)(s/p2 + 1))`` with real poles in rad/s.

    Parameters
    ----------
    p1, p2 : float
        Pole frequencies (rad/s), ``> 0``; ``p2 = inf`` gives a first-order prefilter.
    """

    p1: float
    p2: float = math.inf

    def __post_init__(self):
        object.__setattr__(self, "p1", _finite("p1", self.p1, positive=True))
        object.__setattr__(self, "p2", _finite("p2", self.p2, positive=True, allow_inf=True))

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        return 1.0 / ((s / self.p1 + 1.0) * (s / self.p2 + 1.0))

    def freqresp(self, omega) -> np.ndarray:
        """Complex response ``F(jω)``, same shape as ``omega`` (rad/s)."""
        return self(1j * _omega(omega))

    def text(self, digits: int = 4) -> str:
        """``"1 / ((s/p1 + 1) (s/p2 + 1))"`` with the poles (rad/s) to ``digits``
        significant digits (see :meth:`Rational.text`)."""
        digits = V.significant_digits(digits, "digits")
        f = [f"(s/{p:.{digits}g} + 1)" for p in (self.p1, self.p2) if math.isfinite(p)]
        return "1 / " + (f[0] if len(f) == 1 else "(" + " ".join(f) + ")")

    def tf(self) -> control.TransferFunction:
        den = [1.0 / self.p1, 1.0]
        if not math.isinf(self.p2):
            den = np.polymul(den, [1.0 / self.p2, 1.0])
        return control.tf([1.0], den)

    @property
    def poles(self) -> list[float]:
        return [self.p1, self.p2]

    def to_dict(self) -> dict:
        return {"type": "Prefilter", "p1": self.p1,
                "p2": None if math.isinf(self.p2) else self.p2}


# ---------------------------------------------------------------------- rational controllers
def _factor_polys(zeros, pairs):
    """Monic polynomial prod(s + z) prod(s² + 2 ζ ω s + ω²), highest power first."""
    p = np.array([1.0])
    for z in zeros:
        p = np.polymul(p, [1.0, z])
    for w, zeta in pairs:
        p = np.polymul(p, [1.0, 2.0 * zeta * w, w * w])
    return p


def _pairs(value, name: str) -> tuple[tuple[float, float], ...]:
    out = []
    for k, pair in enumerate(V.sequence(value, name, "(omega, zeta) pairs")):
        try:
            w, zeta = pair
        except (TypeError, ValueError):
            raise TypeError(f"{name}[{k}] must be a pair (omega, zeta) of the factor "
                            f"s² + 2 zeta omega s + omega², got {pair!r}") from None
        w = _finite(f"{name}[{k}] omega", w, positive=True)
        zeta = _finite(f"{name}[{k}] zeta", zeta, nonnegative=True)
        out.append((w, zeta))
    return tuple(out)


def _reals(value, name: str) -> tuple[float, ...]:
    return tuple(_finite(f"{name}[{k}]", v)
                 for k, v in enumerate(V.sequence(value, name, "numbers (rad/s)")))


@dataclass(frozen=True)
class Rational:
    """A rational controller in factored form, gains in the plant's units.

    ``G(s) = kc · Π(s + z_i) · Π(s² + 2ζ_i ω_i s + ω_i²)
    / (s^k · Π(s + p_j) · Π(s² + 2ζ_j ω_j s + ω_j²))``

    Parameters
    ----------
    kc : float
        Gain, ``> 0``: with every factor monic it is the high-frequency gain
        ``lim_{s→∞} s^r G(s)`` for the relative degree ``r``.
    zeros, poles : sequence of float
        Real zeros at ``s = −z`` and poles at ``s = −p`` (rad/s; negative values are
        right-half-plane factors).
    complex_zeros, complex_poles : sequence of (omega, zeta)
        Quadratic factors ``s² + 2ζωs + ω²`` (ω > 0 in rad/s, ζ >= 0; ζ >= 1 gives two real
        roots, so a pair spans both kinds).
    integrators : int
        Poles at the origin, ``k >= 0``.
    """

    kc: float
    zeros: tuple = ()
    poles: tuple = ()
    complex_zeros: tuple = ()
    complex_poles: tuple = ()
    integrators: int = 0

    def __post_init__(self):
        object.__setattr__(self, "kc", _finite("kc", self.kc, positive=True))
        object.__setattr__(self, "zeros", _reals(self.zeros, "zeros"))
        object.__setattr__(self, "poles", _reals(self.poles, "poles"))
        object.__setattr__(self, "complex_zeros", _pairs(self.complex_zeros, "complex_zeros"))
        object.__setattr__(self, "complex_poles", _pairs(self.complex_poles, "complex_poles"))
        object.__setattr__(self, "integrators", V.integer(self.integrators, "integrators",
                                                          minimum=0))

    @classmethod
    def from_coefficients(cls, num, den, tol: float = 1e-9) -> Rational:
        """The factored form of ``num(s)/den(s)`` (coefficients, highest power first).

        Real roots become real factors, complex pairs quadratic factors ``(ω, ζ)``, roots at
        the origin of ``den`` integrators. ``kc`` is the ratio of the leading coefficients.

        Parameters
        ----------
        num, den : array_like
            Real coefficients, highest power first; ``den`` of degree >= that of ``num``
            is not required.
        tol : float
            Roots with ``|Im| <= tol·max(1, |root|)`` count as real; den roots with
            ``|root| <= tol`` as integrators.

        Raises
        ------
        ValueError
            Non-finite or zero leading coefficients, or a numerator root at the origin
            (a differentiating factor has no factored form here).
        """
        tol = V.real(tol, "tol", positive=True)
        if tol >= 1e-2:
            raise ValueError(f"tol must be a small relative tolerance (< 0.01), got {tol!r}")
        num = np.trim_zeros(V.real_array(num, "num", ndim=1), "f")
        den = np.trim_zeros(V.real_array(den, "den", ndim=1), "f")
        if num.size == 0 or den.size == 0:
            raise ValueError("num and den must have a non-zero coefficient")

        def factors(c, name, allow_origin):
            real, pairs, origin = [], [], 0
            for r in np.roots(c):
                if abs(r) <= tol:
                    if not allow_origin:
                        raise ValueError(f"{name} has a root at the origin; a factor s in the "
                                         "numerator has no factored form here")
                    origin += 1
                elif abs(r.imag) <= tol * max(1.0, abs(r)):
                    real.append(-float(r.real))
                elif r.imag > 0:
                    w = float(abs(r))
                    pairs.append((w, float(-r.real / w)))
            return tuple(sorted(real)), tuple(sorted(pairs)), origin

        z, cz, _ = factors(num, "num", False)
        p, cp, k = factors(den, "den", True)
        return cls(float(num[0] / den[0]), zeros=z, poles=p, complex_zeros=cz,
                   complex_poles=cp, integrators=k)

    @property
    def dc_gain(self) -> float:
        """``G(0)`` (``inf`` with integrators)."""
        if self.integrators:
            return math.inf
        return float(self.num[-1] / self.den[-1])

    @property
    def num(self) -> np.ndarray:
        """Numerator coefficients, highest power first."""
        return self.kc * _factor_polys(self.zeros, self.complex_zeros)

    @property
    def den(self) -> np.ndarray:
        """Denominator coefficients, highest power first."""
        d = _factor_polys(self.poles, self.complex_poles)
        return np.concatenate([d, np.zeros(self.integrators)])

    @property
    def relative_degree(self) -> int:
        return (len(self.den) - 1) - (len(self.num) - 1)

    @property
    def high_frequency_gain(self) -> float:
        """``lim_{s→∞} s^r G(s) = kc`` (``r`` the relative degree)."""
        return self.kc

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.polyval(self.num, s) / np.polyval(self.den, s)

    def response(self, omega) -> np.ndarray:
        """Complex ``G(jω)``, same shape as ``omega`` (rad/s)."""
        return self(1j * _omega(omega))

    freqresp = response

    def tf(self) -> control.TransferFunction:
        return control.tf(self.num, self.den)

    def text(self, digits: int = 4) -> str:
        """The factored form with every number to ``digits`` significant digits.

        For printing a result at the digits the computation determines, e.g.
        ``"11.17 (s + 486.1) / (s^2 + 2·0.9225·73.68 s + 73.68^2)"``.

        Parameters
        ----------
        digits : int
            Significant digits (1 to 17).

        Returns
        -------
        str
        """
        digits = V.significant_digits(digits, "digits")

        def g(x):
            return f"{x:.{digits}g}"

        def side(real, quad, k=0):
            f = ["s" + (f"^{k}" if k > 1 else "")] if k else []
            f += [f"(s {'+' if z >= 0 else '-'} {g(abs(z))})" for z in real]
            f += [f"(s^2 + 2·{g(z)}·{g(w)} s + {g(w)}^2)" for w, z in quad]
            return f

        num = side(self.zeros, self.complex_zeros)
        den = side(self.poles, self.complex_poles, self.integrators)
        out = " ".join([g(self.kc), *num])
        if not den:
            return out
        return out + " / " + (den[0] if len(den) == 1 else "(" + " ".join(den) + ")")

    def to_dict(self) -> dict:
        return {"type": "Rational", "kc": self.kc, "zeros": list(self.zeros),
                "poles": list(self.poles),
                "complex_zeros": [list(p) for p in self.complex_zeros],
                "complex_poles": [list(p) for p in self.complex_poles],
                "integrators": self.integrators}


@dataclass(frozen=True)
class FilteredPID:
    """PID with a first-order derivative filter, ``kp + ki/s + kd s/(tau s + 1)``.

    The controller a robot joint runs: its gain stays finite at high frequency
    (``kp + kd/tau``, relative degree 0) where the ideal PID's grows without limit.

    Parameters
    ----------
    kp, ki, kd : float
        Gains, ``>= 0`` (as :class:`PID`).
    tau : float
        Filter time constant in s, ``> 0`` (the filter pole is at ``1/tau`` rad/s).
    """

    kp: float
    ki: float
    kd: float
    tau: float

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _finite(name, getattr(self, name), nonnegative=True))
        object.__setattr__(self, "tau", _finite("tau", self.tau, positive=True))
        if self.kp == self.ki == self.kd == 0:
            raise ValueError("a PID needs at least one non-zero gain (kp, ki or kd)")

    @property
    def num(self) -> np.ndarray:
        # (kp + ki/s)(tau s + 1) + kd s over s (tau s + 1)
        return np.array([self.kp * self.tau + self.kd, self.kp + self.ki * self.tau, self.ki])

    @property
    def den(self) -> np.ndarray:
        return np.array([self.tau, 1.0, 0.0])

    @property
    def relative_degree(self) -> int:
        return 0

    @property
    def high_frequency_gain(self) -> float:
        """``lim_{s→∞} G(s) = kp + kd/tau``."""
        return self.kp + self.kd / self.tau

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.kp + self.ki / s + self.kd * s / (self.tau * s + 1.0)

    def response(self, omega) -> np.ndarray:
        return self(1j * _omega(omega))

    freqresp = response

    def tf(self) -> control.TransferFunction:
        return control.tf(self.num, self.den)

    def to_dict(self) -> dict:
        return {"type": "FilteredPID", **asdict(self)}


_TYPES = {"PID": PID, "LagLead": LagLead, "Prefilter": Prefilter, "FilteredPID": FilteredPID,
          "Rational": Rational}
_INF_FIELDS = {"LagLead": ("T2", "a"), "Prefilter": ("p2",)}


def from_dict(d: dict):
    """Rebuild a controller or prefilter from :meth:`to_dict` output (JSON-safe).

    ``None`` stands for ``inf`` in the fields that may be infinite (``T2``, ``a``, ``p2``).
    """
    if not isinstance(d, dict) or d.get("type") not in _TYPES:
        raise ValueError(f"d must be a dict with 'type' in {sorted(_TYPES)}, got {d!r}")
    kind = d["type"]
    kw = {k: v for k, v in d.items() if k != "type"}
    for k in _INF_FIELDS.get(kind, ()):
        if kw.get(k) is None:
            kw[k] = math.inf
    return _TYPES[kind](**kw)


class Controller:
    """A SISO controller in one form: its response at complex ``s`` and, if it has one, its
    transfer function. Made by :func:`as_controller`.

    Attributes
    ----------
    source : object
        The object given (PID, LagLead, Prefilter, transfer function, callable or number).
    name : str
        The argument's name, for error messages.
    """

    def __init__(self, source, name: str, func, make_tf=None):
        self.source = source
        self.name = name
        self._func = func  # vectorised response at complex s
        self._make_tf = make_tf  # zero-argument: the transfer function, or None

    def __repr__(self) -> str:
        return f"Controller({self.name}: {self.source!r})"

    def __call__(self, s) -> np.ndarray:
        """Complex response at ``s`` (any shape), same shape as ``s``."""
        s = np.asarray(s, dtype=complex)
        try:
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                out = np.asarray(self._func(s), dtype=complex)
            return np.broadcast_to(out.reshape(s.shape) if out.size == s.size else out,
                                   s.shape).copy()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.name}(s) must return complex values, one per s ({exc}); "
                             "a callable controller must be vectorised in s") from None

    def freqresp(self, omega) -> np.ndarray:
        """Complex response ``G(jω)``, same shape as ``omega`` (rad/s)."""
        return self(1j * np.asarray(omega, dtype=float))

    @property
    def has_tf(self) -> bool:
        """Whether the controller has a transfer function (not a bare callable)."""
        return self._make_tf is not None

    def tf(self) -> control.TransferFunction:
        """The controller as a SISO ``control.TransferFunction``.

        Raises
        ------
        ValueError
            For a callable ``f(s)``: it has no polynomials, which closed-loop poles and step
            responses need; pass a PID, LagLead, Prefilter or transfer function.
        """
        if self._make_tf is None:
            raise ValueError(f"{self.name} is a callable f(s) without polynomials; closed-loop "
                             "poles and step responses need a PID, LagLead, Prefilter or SISO "
                             "control.TransferFunction")
        return self._make_tf()

    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of :meth:`tf`, 1-D float arrays, highest power first."""
        num, den = tf_coefficients(self.tf())
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise ValueError(f"{self.name} has non-finite coefficients")
        return num, den


def as_controller(obj, name: str = "controller", *, numbers: bool = False) -> Controller:
    """The one reading of a controller argument: a :class:`Controller`.

    Parameters
    ----------
    obj : PID, LagLead, Prefilter, control.TransferFunction or callable
        A controller of this module, a SISO transfer function, or a vectorised callable
        ``f(s)`` of complex ``s`` (its frequency response only). An object that is already a
        :class:`Controller` is returned as it is.
    name : str
        The argument's name, for error messages.
    numbers : bool
        Also accept a number (a static gain; a complex one has a frequency response but no
        transfer function), as the diagonal entries of a MIMO controller may be.

    Returns
    -------
    Controller

    Raises
    ------
    TypeError
        Anything else (naming ``name`` and what is accepted).
    ValueError
        A transfer function that is not SISO.
    """
    V.string(name, "name")
    if isinstance(obj, Controller):
        return obj
    if isinstance(obj, (PID, LagLead, Prefilter, FilteredPID, Rational)):
        return Controller(obj, name, obj, obj.tf)
    if isinstance(obj, control.TransferFunction):
        if obj.ninputs != 1 or obj.noutputs != 1:
            raise ValueError(f"{name} must be SISO, got {obj.noutputs} x {obj.ninputs}")
        return Controller(obj, name, lambda s: np.asarray(obj(s.ravel()), dtype=complex),
                          lambda: obj)
    if numbers and V.is_real_number(obj):
        k = V.real(obj, name)
        return Controller(obj, name, lambda s: np.full(np.shape(s), complex(k)),
                          lambda: control.tf([k], [1.0]))
    if numbers and isinstance(obj, (complex, np.complexfloating)):
        c = complex(obj)  # a complex constant: a frequency response, no transfer function
        if not np.isfinite(c):
            raise ValueError(f"{name} must be finite, got {obj!r}")
        return Controller(obj, name, lambda s: np.full(np.shape(s), c))
    if callable(obj) and not isinstance(obj, (type, control.LTI)):
        return Controller(obj, name, obj)
    extra = ", a number" if numbers else ""
    raise TypeError(f"{name} must be a PID, FilteredPID, LagLead, Rational, Prefilter, SISO "
                    f"control.TransferFunction{extra} or callable f(s), got "
                    f"{type(obj).__name__}")

"""Controller structures: the families of controllers the optimiser searches.

* :class:`FixedStructure` — rational controllers of fixed structure,
  ``kc · Π(s + z_i) · Π(s² + 2ζω s + ω²) / (s^k · Π(s + p_j) · Π(s² + 2ζω s + ω²))``, with
  the numbers of real and quadratic factors and of integrators fixed (``lead`` and ``lag``
  networks among them).
* :class:`PIDStructure` — the PID family of eq. 9 (PID, PI, PD; real, complex or either
  zeros; an optional derivative filter, free or fixed).

A structure maps a row of shape parameters (log10 of zero and pole frequencies and of damping
ratios, inside :meth:`FixedStructure.box`) to monic polynomials
(:meth:`FixedStructure.coefficients`, vectorised over rows) and, with the gain ``kc`` the
optimiser solves for, to a controller of :mod:`qftlab.controllers`
(:meth:`FixedStructure.controller`: a :class:`~qftlab.controllers.Rational`, or for a PID
structure a :class:`~qftlab.controllers.PID` or :class:`~qftlab.controllers.FilteredPID`).
:func:`qftlab.design.optimal_controller` searches them; :func:`qftlab.prefilter.design_prefilter`
searches prefilters of this form too.

Frequencies are in rad/s; damping ratios are dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _validate as V
from ._poly import polymul
from .controllers import PID, FilteredPID, Rational

__all__ = ["ZETA_ANY", "ZETA_COMPLEX", "FixedStructure", "PIDStructure"]

#: Default range of the damping ratio of a quadratic factor that may have real or complex
#: roots (zeta >= 1: two real roots, up to a ratio of about 4 zeta² between them).
ZETA_ANY = (0.05, 1e3)
#: Default range of a genuinely complex pair (zeta < 1).
ZETA_COMPLEX = (0.05, 1.0)


def _range_pair(value, name: str, unit: str = "") -> tuple[float, float]:
    items = V.sequence(value, name, f"two numbers (lo, hi){unit}")
    if len(items) != 2:
        raise ValueError(f"{name} must be (lo, hi){unit}, got {len(items)} values")
    lo, hi = (V.real(v, name, positive=True) for v in items)
    if not lo < hi:
        raise ValueError(f"{name} must be (lo, hi) with 0 < lo < hi{unit}, got ({lo}, {hi})")
    return lo, hi


def _ratio(value) -> float:
    r = V.real(value, "max_ratio", positive=True)
    if not r > 1:
        raise ValueError(f"max_ratio must be a pole/zero ratio above 1, got {r!r}")
    return r


def _count(value, name: str) -> int:
    return V.integer(value, name, minimum=0)


@dataclass(frozen=True)
class FixedStructure:
    """A family of rational controllers of fixed structure (for the optimiser).

    ``G(s) = kc · Π(s + z_i) · Π(s² + 2ζω s + ω²) / (s^k · Π(s + p_j) · Π(s² + 2ζω s + ω²))``
    with ``zeros`` real zeros, ``complex_zeros`` quadratic zero factors, ``poles`` real poles,
    ``complex_poles`` quadratic pole factors and ``integrators`` poles at the origin. The
    search varies the zero and pole frequencies (and damping ratios) on a log scale; the gain
    ``kc`` (the high-frequency gain ``lim s^r G(s)``, ``r`` the relative degree) is solved
    for, not searched.

    Parameters
    ----------
    zeros, poles, complex_zeros, complex_poles, integrators : int
        Numbers of factors of each kind (>= 0). E.g. ``FixedStructure(zeros=1, poles=2)`` is
        ``kc (s + z)/((s + p1)(s + p2))``.
    zeta_range : (float, float)
        Damping ratios of the quadratic factors, ``0 < lo < hi``; the default
        :data:`ZETA_COMPLEX` keeps them complex (``hi = 1``), :data:`ZETA_ANY` lets each
        pair be real or complex.
    lead_lag : {None, "lead", "lag"}
        For one zero and one pole: keep the pole above (lead) or below (lag) the zero.
    name : str
        Label for tables.
    """

    zeros: int = 0
    poles: int = 0
    complex_zeros: int = 0
    complex_poles: int = 0
    integrators: int = 0
    zeta_range: tuple = ZETA_COMPLEX
    lead_lag: str | None = None
    name: str = ""

    def __post_init__(self):
        for f in ("zeros", "poles", "complex_zeros", "complex_poles", "integrators"):
            object.__setattr__(self, f, _count(getattr(self, f), f))
        object.__setattr__(self, "zeta_range", _range_pair(self.zeta_range, "zeta_range"))
        if self.lead_lag is not None:
            V.choice(self.lead_lag, "lead_lag", ("lead", "lag"))
            if (self.zeros, self.poles, self.complex_zeros, self.complex_poles) != (1, 1, 0, 0):
                raise ValueError("lead_lag applies to one real zero and one real pole "
                                 "(FixedStructure(zeros=1, poles=1, lead_lag='lead'))")
        if self.n_params == 0:
            raise ValueError("the structure has no zero or pole to place; a pure gain "
                             "kc/s^k needs no search (give at least one zero or pole)")
        V.string(self.name, "name", empty=True)

    @classmethod
    def lead(cls, max_ratio: float = 1e3) -> FixedStructure:
        """Lead network ``kc (s + z)/(s + p)``, ``z < p <= max_ratio z``.

        ``max_ratio`` (> 1) is the largest pole/zero ratio searched.
        """
        return cls(zeros=1, poles=1, lead_lag="lead", name="lead",
                   zeta_range=(1.0, _ratio(max_ratio)))

    @classmethod
    def lag(cls, max_ratio: float = 1e3) -> FixedStructure:
        """Lag network ``kc (s + z)/(s + p)``, ``z/max_ratio <= p < z``.

        ``max_ratio`` (> 1) is the largest zero/pole ratio searched.
        """
        return cls(zeros=1, poles=1, lead_lag="lag", name="lag",
                   zeta_range=(1.0, _ratio(max_ratio)))

    @property
    def n_params(self) -> int:
        """Searched shape parameters: one per real factor, two per quadratic one."""
        return self.zeros + self.poles + 2 * (self.complex_zeros + self.complex_poles)

    @property
    def relative_degree(self) -> int:
        return (self.poles + 2 * self.complex_poles + self.integrators
                - self.zeros - 2 * self.complex_zeros)

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        parts = [f"{n} {k}" for n, k in ((self.zeros, "real zero(s)"),
                                         (self.complex_zeros, "quadratic zero factor(s)"),
                                         (self.poles, "real pole(s)"),
                                         (self.complex_poles, "quadratic pole factor(s)"),
                                         (self.integrators, "integrator(s)")) if n]
        return ", ".join(parts)

    def box(self, omega_range) -> list[tuple[float, float]]:
        """Search box of the shape parameters: log10 of frequencies within ``omega_range``
        (rad/s), log10 of damping ratios within :attr:`zeta_range`."""
        lw = (math.log10(omega_range[0]), math.log10(omega_range[1]))
        lz = (math.log10(self.zeta_range[0]), math.log10(self.zeta_range[1]))
        if self.lead_lag is not None:
            return [lw, lz]  # the zero, and the pole/zero ratio
        return ([lw] * (self.zeros + self.poles)
                + [lw, lz] * (self.complex_zeros + self.complex_poles))

    def _factors(self, X: np.ndarray):
        """Real zeros, real poles, quadratic zeros and poles (frequency, zeta) of rows X."""
        X = np.atleast_2d(np.asarray(X, float))
        v = 10.0 ** X
        if self.lead_lag is not None:
            z = v[:, :1]
            p = z * v[:, 1:2] if self.lead_lag == "lead" else z / v[:, 1:2]
            return z, p, np.zeros((len(v), 0, 2)), np.zeros((len(v), 0, 2))
        i = 0
        z = v[:, i:i + self.zeros]
        i += self.zeros
        p = v[:, i:i + self.poles]
        i += self.poles
        cz = v[:, i:i + 2 * self.complex_zeros].reshape(len(v), -1, 2)
        i += 2 * self.complex_zeros
        cp = v[:, i:i + 2 * self.complex_poles].reshape(len(v), -1, 2)
        return z, p, cz, cp

    def root_excess(self, X, omega_range) -> np.ndarray:
        """How far (decades) the roots of each row's factors leave ``omega_range`` (rad/s).

        A quadratic factor with ``zeta > 1`` has two real roots ``ω (ζ ± sqrt(ζ² − 1))``
        that can lie far outside the range its ``ω`` was searched in (a PID with a zero pair
        of large ``ζ`` is a PI with a huge gain plus a small derivative term); the optimiser
        treats a shape with an excess as infeasible. Real factors and complex pairs are
        searched inside the range and have no excess.

        Returns
        -------
        numpy.ndarray, shape (S,)
            ``max`` over the factors of ``log10`` distance outside the range (0 inside).
        """
        lo, hi = (math.log10(v) for v in omega_range)
        z, p, cz, cp = self._factors(np.atleast_2d(np.asarray(X, float)))
        q = np.concatenate([cz, cp], axis=1)
        out = np.zeros(q.shape[0])
        if q.shape[1]:
            w, zeta = q[..., 0], q[..., 1]
            root = np.sqrt(np.maximum(zeta * zeta - 1.0, 0.0))
            r_hi, r_lo = np.log10(w * (zeta + root)), np.log10(w / (zeta + root))
            out = np.maximum(np.maximum(r_hi - hi, lo - r_lo), 0.0).max(axis=1)
        return out

    def coefficients(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Monic numerator and denominator (``kc = 1``) of every row of shape parameters.

        Parameters
        ----------
        X : array_like, shape (S, n_params)
            Rows of shape parameters in the units of :meth:`box`.

        Returns
        -------
        num, den : numpy.ndarray
            ``(S, deg + 1)`` coefficients, highest power first.
        """
        X = V.real_array(X, "X", what=f"shape parameters (S, {self.n_params})")
        X = np.atleast_2d(X)
        if X.ndim != 2 or X.shape[1] != self.n_params or X.shape[0] == 0:
            raise ValueError(f"X must have shape (S, {self.n_params}): one row of shape "
                             f"parameters per candidate, got {X.shape}")
        z, p, cz, cp = self._factors(X)
        one = np.ones((z.shape[0], 1))
        num, den = one, one
        for k in range(z.shape[1]):
            num = polymul(num, np.stack([one[:, 0], z[:, k]], axis=1))
        for k in range(cz.shape[1]):
            w, zeta = cz[:, k, 0], cz[:, k, 1]
            num = polymul(num, np.stack([one[:, 0], 2 * zeta * w, w * w], axis=1))
        for k in range(p.shape[1]):
            den = polymul(den, np.stack([one[:, 0], p[:, k]], axis=1))
        for k in range(cp.shape[1]):
            w, zeta = cp[:, k, 0], cp[:, k, 1]
            den = polymul(den, np.stack([one[:, 0], 2 * zeta * w, w * w], axis=1))
        den = np.concatenate([den, np.zeros((den.shape[0], self.integrators))], axis=1)
        return num, den

    def controller(self, x, kc: float):
        """The controller of shape parameters ``x`` and gain ``kc`` (a
        :class:`~qftlab.controllers.Rational`)."""
        z, p, cz, cp = self._factors(np.asarray(x, float)[None])
        p = np.concatenate([p, np.array([self._extra_poles()])], axis=1)
        return Rational(float(kc), zeros=tuple(z[0]), poles=tuple(p[0]),
                        complex_zeros=tuple(map(tuple, cz[0])),
                        complex_poles=tuple(map(tuple, cp[0])), integrators=self.integrators)

    def _extra_poles(self) -> tuple:
        """Real poles fixed by the structure, not searched (rad/s)."""
        return ()

    def describe(self) -> dict:
        return {"structure": "FixedStructure", "zeros": self.zeros, "poles": self.poles,
                "complex_zeros": self.complex_zeros, "complex_poles": self.complex_poles,
                "integrators": self.integrators, "zeta_range": list(self.zeta_range),
                "lead_lag": self.lead_lag, "relative_degree": self.relative_degree}


@dataclass(frozen=True)
class PIDStructure(FixedStructure):
    """The PID family of eq. 9 for :func:`qftlab.design.optimal_controller`.

    Parameters
    ----------
    kind : {"pid", "pi", "pd"}
        Ideal PID ``kp + ki/s + kd s``, PI or PD.
    zeros : {"any", "real", "complex"}
        For the PID: its two zeros real or complex (eq. 9's general form: the optimiser
        searches both kinds, each in its own coordinates, and keeps the better; as a
        structure on its own, one quadratic factor with ``zeta`` in :data:`ZETA_ANY`), two
        real zeros only (eq. 11, ``K T1 (s + 1/T1)(s + 1/T2)/s``), or a complex pair only.
    derivative_filter : None, "free" or float
        ``None``: the ideal PID (relative degree −1). ``"free"``: a filtered PID
        ``kp + ki/s + kd s/(tau s + 1)`` with the filter pole searched; a number: the filter
        pole fixed at that frequency (rad/s), e.g. a robot controller's filter.
    """

    kind: str = "pid"
    zero_kind: str = "any"
    derivative_filter: object = None

    def __init__(self, kind: str = "pid", zeros: str = "any", derivative_filter=None):
        V.choice(kind, "kind", ("pid", "pi", "pd"))
        V.choice(zeros, "zeros", ("any", "real", "complex"))
        if not (derivative_filter is None or (isinstance(derivative_filter, str)
                                              and derivative_filter == "free")):
            if isinstance(derivative_filter, str):
                raise ValueError(f"derivative_filter must be None, 'free' or a pole frequency "
                                 f"in rad/s, got {derivative_filter!r}")
            derivative_filter = V.real(derivative_filter, "derivative_filter", positive=True,
                                       unit="(rad/s)")
        if kind == "pi" and derivative_filter is not None:
            raise ValueError("a PI has no derivative term to filter; derivative_filter=None")
        n_real = {"pid": 2 if zeros == "real" else 0, "pi": 1, "pd": 1}[kind]
        n_pair = 1 if kind == "pid" and zeros != "real" else 0
        free = derivative_filter == "free"
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "zero_kind", zeros)
        object.__setattr__(self, "derivative_filter", derivative_filter)
        name = kind.upper() + ("" if kind != "pid" else f" ({zeros} zeros)") + (
            "" if derivative_filter is None else ", filtered")
        FixedStructure.__init__(self, zeros=n_real, poles=1 if free else 0,
                                complex_zeros=n_pair, complex_poles=0,
                                integrators=0 if kind == "pd" else 1,
                                zeta_range=ZETA_ANY if zeros == "any" else ZETA_COMPLEX,
                                name=name)

    def _fixed_pole(self):
        return (None if self.derivative_filter in (None, "free")
                else float(self.derivative_filter))

    def _extra_poles(self) -> tuple:
        p = self._fixed_pole()
        return () if p is None else (p,)

    @property
    def relative_degree(self) -> int:
        base = FixedStructure.relative_degree.fget(self)
        return base + (1 if self._fixed_pole() is not None else 0)

    def coefficients(self, X):
        num, den = FixedStructure.coefficients(self, X)
        p = self._fixed_pole()
        if p is not None:
            den = polymul(den, np.array([[1.0, p]]))
        return num, den

    def controller(self, x, kc: float):
        """A :class:`~qftlab.controllers.PID` (ideal) or
        :class:`~qftlab.controllers.FilteredPID` of shape ``x`` and gain ``kc``."""
        num, den = self.coefficients(np.asarray(x, float)[None])
        num, den = kc * num[0], den[0]
        if self.derivative_filter is None:
            # kd s² + kp s + ki over s (PID, PI) or kd s + kp (PD)
            if self.kind == "pid":
                return PID(kp=num[1], ki=num[2], kd=num[0])
            if self.kind == "pi":
                return PID(kp=num[0], ki=num[1], kd=0.0)
            return PID(kp=num[1], ki=0.0, kd=num[0])
        # kc (s² + a s + b)/(s (s + p)): ki = kc b/p, kp = kc (a − b/p)/p, kd = (kc − kp)/p
        p = den[-2] if self.kind != "pd" else den[-1]
        if self.kind == "pd":  # kc (s + z)/(s + p): kp = kc z/p, kd = (kc − kp)/p
            kp, ki = num[1] / p, 0.0
        else:
            ki = num[2] / p
            kp = (num[1] - ki) / p
        kd = (num[0] - kp) / p
        if min(kp, ki, kd) < 0:
            # the zeros and the filter pole are placed so that the controller is not a PID
            # with non-negative gains: it is still this rational controller
            return FixedStructure.controller(self, x, kc)
        return FilteredPID(kp=kp, ki=ki, kd=kd, tau=1.0 / p)

    def describe(self) -> dict:
        out = FixedStructure.describe(self)
        out.update(structure="PIDStructure", kind=self.kind, zeros_kind=self.zero_kind,
                   derivative_filter=self.derivative_filter)
        return out

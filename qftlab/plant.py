"""Uncertain parametric plant families: the engine's one plant type.

A :class:`ParametricPlant` is a SISO plant ``P(s; p1, p2, ...)`` whose parameters lie in
closed intervals. Built from its coefficients (:meth:`ParametricPlant.rational`), it knows
both its frequency response and the polynomials of every member, so templates and bounds
(responses) and closed-loop poles, the automatic design and step responses (coefficients)
all take the same object:

>>> plant = ParametricPlant.rational(lambda a, b: ([a], [1, b, 0]),
...                                  {"a": (0.62, 1.1), "b": (0.01, 30.0)},
...                                  nominal={"a": 0.62, "b": 0.01}, spacing={"b": "log"})
>>> samples = plant.grid(n=41)
>>> plant.freqresp([0.7, 2.0], samples).shape
(2, 1681)
>>> plant.coefficients(samples)[1].shape
(1681, 3)

A plant can also be given by a *vectorised* response function ``f(s, **params)`` that
broadcasts ``s`` against the parameter arrays (``ParametricPlant(lambda s, a, b: a / (s *
(s + b)), ...)``); it then serves templates and bounds, and where coefficients are needed
the error names the fix. Either function is called once when the plant is built
(:mod:`qftlab._plant_functions`): a wrong signature, a function that is not vectorised, or
a scalar or mis-shaped result raises a ``ValueError`` at once.

Samplings of the parameter box (:class:`ParameterSamples`): a tensor grid with linear or
log spacing per parameter, the box's edges (every 1-D edge of the box, the usual QFT choice
for the template boundary), the corners, seeded random points, explicit points, and the
default sampling :meth:`ParametricPlant.default_samples`, chosen by the number of uncertain
parameters and refined at the design frequencies until the template outline stops moving.
A sampling larger than :data:`POINT_BUDGET` samples warns (:class:`PointBudgetWarning`) when
it is made, naming its size. Frequencies are in rad/s throughout.

The module is longer than the package's usual ~800 lines because the default sampling's rule
is stated in full where it is called (:meth:`ParametricPlant.default_samples`); its kernels,
which know nothing of parameter names or intervals, live in :mod:`qftlab._sampling`. The
samplings stay methods of the plant: each needs its parameter box, spacings and nominal, the
one description of the family that the plant owns.
"""

from __future__ import annotations

import inspect
import itertools
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from . import _validate as V
from ._plant_functions import (
    TransferFunctionBuilder,
    check_builder,
    check_response,
    rational_response,
)
from ._poly import stack_coefficients
from ._sampling import FULL_GRID_PARAMETERS, RULES, unit_samples

__all__ = ["DEFAULT_TOL_DB", "DEFAULT_TOL_DEG", "FULL_GRID_PARAMETERS", "MAX_SAMPLES",
           "POINT_BUDGET", "ParameterSamples", "ParametricPlant", "PointBudgetWarning",
           "check_frequencies", "check_samples", "integrator_lag"]

_SPACINGS = ("linear", "log")
#: Largest sampling of a parameter box accepted (a response array of this many samples at a
#: few frequencies already takes gigabytes).
MAX_SAMPLES = 10**7
#: Point budget: a sampling of more samples than this warns (:class:`PointBudgetWarning`)
#: when it is made, naming its size; the default sampling stops refining at it. Templates,
#: bounds and family checks over such a sampling still run (memory stays bounded: the bound
#: engine works in chunks), but their time grows with it.
POINT_BUDGET = 100_000
#: Default outline tolerance of :meth:`ParametricPlant.default_samples` (dB, degrees).
DEFAULT_TOL_DB = 0.25
DEFAULT_TOL_DEG = 0.5


class PointBudgetWarning(UserWarning):
    """A sampling (or an evaluation over one) larger than the stated point budget."""


def _warn_budget(n: int, what: str, budget: int = POINT_BUDGET, stacklevel: int = 3) -> None:
    """Warn (:class:`PointBudgetWarning`) when ``n`` samples exceed the point budget."""
    if n > budget:
        warnings.warn(
            f"{what} has {n} samples, more than the point budget plant.POINT_BUDGET = "
            f"{budget}: templates, bounds and family checks over it take time in proportion; "
            "plant.default_samples(omega) samples the box's edges, corners and seeded interior "
            "points to a stated outline tolerance instead",
            PointBudgetWarning, stacklevel=stacklevel)


def check_frequencies(omega, *, name: str = "omega", increasing: bool = False) -> np.ndarray:
    """Validate design frequencies.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s (scalar or 1-D).
    name : str
        Argument name used in error messages.
    increasing : bool
        Also require strictly increasing values.

    Returns
    -------
    numpy.ndarray
        1-D float array.

    Raises
    ------
    TypeError
        Not numbers (a string, ``None``, complex values, ...).
    ValueError
        Empty, non-finite, non-positive or (with ``increasing``) not strictly increasing.
    """
    w = np.atleast_1d(
        V.as_array(omega, name, float, "frequencies in rad/s (a 1-D array of positive numbers)")
    )
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of frequencies in rad/s")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{name} contains non-finite values; give finite frequencies in rad/s")
    if np.any(w <= 0):
        raise ValueError(f"{name} must be positive (rad/s); got min {w.min()!r}")
    if increasing and np.any(np.diff(w) <= 0):
        raise ValueError(f"{name} must be strictly increasing; sort it and drop duplicates")
    return w


@dataclass(frozen=True)
class ParameterSamples:
    """A finite set of points of a plant's parameter box.

    Attributes
    ----------
    values : dict of str -> numpy.ndarray
        One 1-D array of length ``n`` per parameter name.
    kind : str
        ``"grid"``, ``"edges"``, ``"corners"``, ``"random"``, ``"points"`` or
        ``"adaptive"`` (:meth:`ParametricPlant.default_samples`).
    boundary : numpy.ndarray or None
        Indices (into the samples) of a closed polygon that traces the image of the
        parameter box's boundary, in order, when the sampling has one (a grid or the edges
        of a box with exactly two uncertain parameters). ``None`` otherwise. Used for
        template outlines and for the outline reduction of the bound computation.
    shape : tuple of int or None
        Grid shape (one entry per parameter, in ``values`` order) for ``kind="grid"``.
    """

    values: dict[str, np.ndarray]
    kind: str = "points"
    boundary: np.ndarray | None = None
    shape: tuple[int, ...] | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        V.mapping(self.values, "values", "a mapping of parameter name -> 1-D array")
        if not self.values:
            raise ValueError("values must give at least one parameter")
        vals = {
            V.string(k, "values key"): V.real_array(v, f"values[{k!r}]", nonempty=False)
            for k, v in self.values.items()
        }
        lengths = {v.shape for v in vals.values()}
        if len(lengths) != 1 or len(next(iter(lengths))) != 1:
            raise ValueError("values must be 1-D arrays of equal length, one per parameter")
        object.__setattr__(self, "values", vals)
        V.choice(self.kind, "kind", ("grid", "edges", "corners", "random", "points",
                                     "adaptive"))
        if self.boundary is not None:
            b = V.real_array(self.boundary, "boundary", ndim=1)
            n = len(self)
            if np.any(b != np.round(b)) or b.min() < 0 or b.max() >= n:
                raise ValueError(f"boundary must hold sample indices in [0, {n}), got {b!r}")
            object.__setattr__(self, "boundary", b.astype(int))

    def __len__(self) -> int:
        return int(next(iter(self.values.values())).size)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.values)

    def as_array(self) -> np.ndarray:
        """Samples as an ``(n, n_params)`` array (columns in :attr:`names` order)."""
        return np.column_stack([self.values[k] for k in self.names])

    def describe(self) -> dict:
        """JSON-friendly description (kind, size, shape and the sampling options)."""
        out = {"kind": self.kind, "n": len(self)}
        if self.shape is not None:
            out["shape"] = list(self.shape)
        out.update(self.meta)
        return out


def _check_interval(name: str, interval) -> tuple[float, float]:
    if isinstance(interval, (str, bytes, Mapping)) or interval is None:
        raise TypeError(
            f"parameter {name!r}: interval must be (lo, hi) numbers, got {type(interval).__name__}"
        )
    try:
        seq = tuple(interval)
    except TypeError:
        seq = (interval, interval)
    if len(seq) == 0:
        raise ValueError(f"parameter {name!r}: empty interval; give (lo, hi)")
    if len(seq) == 1:
        seq = (seq[0], seq[0])
    if len(seq) != 2:
        raise ValueError(f"parameter {name!r}: interval must be (lo, hi), got {interval!r}")
    lo, hi = (V.real(x, f"parameter {name!r}: interval end", finite=False) for x in seq)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"parameter {name!r}: interval ({lo}, {hi}) is not finite")
    if lo > hi:
        raise ValueError(
            f"parameter {name!r}: reversed interval ({lo}, {hi}); give it as (low, high)"
        )
    return lo, hi


def _spaced(name: str, lo: float, hi: float, n: int, spacing: str) -> np.ndarray:
    if n < 1:
        raise ValueError(f"parameter {name!r}: number of samples must be >= 1, got {n}")
    if lo == hi or n == 1:
        return np.array([lo]) if n == 1 or lo == hi else np.full(n, lo)
    if spacing == "linear":
        return np.linspace(lo, hi, n)
    if lo * hi <= 0:
        raise ValueError(
            f"parameter {name!r}: log spacing needs an interval of one sign without zero, "
            f"got ({lo}, {hi}); use spacing='linear'"
        )
    sign = np.sign(lo)
    return sign * np.geomspace(abs(lo), abs(hi), n)


class ParametricPlant:
    """An uncertain SISO plant family with interval parameters: the engine's one plant type.

    Build it from a vectorised response function (this constructor) or, better, from its
    coefficients with :meth:`rational`: a rational plant knows both its frequency response
    and the polynomial coefficients of every member, so one object serves templates and
    bounds (responses) as well as closed-loop poles, the automatic design and step responses
    (coefficients, :meth:`coefficients`). A response-function plant serves the first group
    and raises a ``ValueError`` naming the fix where coefficients are needed.

    Parameters
    ----------
    response : callable
        ``response(s, **params) -> complex array``; must broadcast ``s`` (complex, rad/s)
        against the parameter arrays (numpy ufuncs do this for free), e.g.
        ``lambda s, k, a: k / (s * (s + a))``.
    parameters : mapping of str -> (lo, hi)
        Closed interval of each parameter. ``lo == hi`` fixes a parameter.
    nominal : mapping of str -> float, optional
        The nominal member; default the centre of the parameter box (the midpoint
        ``(lo + hi)/2`` of each interval, as :attr:`qftlab.paper.ElementInterval.nominal`).
        Must lie in the box.
    spacing : str or mapping of str -> str, optional
        Default sample spacing per parameter, ``"linear"`` (default) or ``"log"``.
    name : str
        Label used in tables and figures.

    Attributes
    ----------
    builder : callable or None
        The coefficient builder of a rational plant (:meth:`rational`), else ``None``.

    Raises
    ------
    ValueError
        Reversed, empty or non-finite intervals, a nominal outside the box, an unknown
        spacing (each message names the parameter); a response function that does not take
        ``(s, **params)``, is not vectorised, or returns a scalar or an array of the wrong
        shape when it is called once, at construction, with the nominal values and with a
        small vector of samples.
    """

    def __init__(
        self,
        response: Callable,
        parameters: Mapping[str, Sequence[float]],
        nominal: Mapping[str, float] | None = None,
        spacing: str | Mapping[str, str] = "linear",
        name: str = "P",
    ):
        if not callable(response):
            raise TypeError("response must be callable as response(s, **params)")
        self._set_box(parameters, nominal, spacing, name)
        check_response(response, self.names, self._probes())
        self.response = response
        self.builder = None

    def _set_box(self, parameters, nominal, spacing, name) -> None:
        """Check and store the parameter box, nominal, spacing and name."""
        V.mapping(parameters, "parameters", "a mapping of parameter name -> (lo, hi)")
        if not parameters:
            raise ValueError("parameters must name at least one parameter interval")
        self.name = V.string(name, "name", empty=True)
        self.parameters = {
            V.string(k, "parameter name"): _check_interval(k, v) for k, v in parameters.items()
        }
        if isinstance(spacing, str):
            spacing = dict.fromkeys(self.parameters, spacing)
        V.mapping(spacing, "spacing", "'linear', 'log' or a mapping of parameter -> spacing")
        self.spacing = {k: spacing.get(k, "linear") for k in self.parameters}
        for k, sp in self.spacing.items():
            if sp not in _SPACINGS:
                raise ValueError(f"parameter {k!r}: spacing must be 'linear' or 'log', got {sp!r}")
        unknown = set(spacing) - set(self.parameters)
        if unknown:
            raise ValueError(f"spacing names unknown parameters {sorted(unknown)}")
        if nominal is None:
            nominal = {k: 0.5 * (lo + hi) for k, (lo, hi) in self.parameters.items()}
        V.mapping(nominal, "nominal", "a mapping of parameter name -> value")
        missing = set(self.parameters) - set(nominal)
        extra = set(nominal) - set(self.parameters)
        if missing or extra:
            raise ValueError(
                f"nominal must give exactly the parameters {sorted(self.parameters)}; "
                f"missing {sorted(missing)}, unknown {sorted(extra)}"
            )
        nom = {}
        for k, (lo, hi) in self.parameters.items():
            v = V.real(nominal[k], f"nominal[{k!r}]", finite=False)
            if not np.isfinite(v):
                raise ValueError(f"parameter {k!r}: nominal value {v} is not finite")
            if not lo <= v <= hi:
                raise ValueError(f"parameter {k!r}: nominal {v} lies outside [{lo}, {hi}]")
            nom[k] = v
        self.nominal = nom

    def _probes(self) -> tuple[dict, dict]:
        """The parameter values of the construction check: the nominal member, and the
        vector (low end, nominal, high end) of every parameter."""
        nominal = {k: float(v) for k, v in self.nominal.items()}
        vector = {k: np.array([lo, self.nominal[k], hi]) for k, (lo, hi) in
                  self.parameters.items()}
        return nominal, vector

    # ------------------------------------------------------------------ constructors
    @classmethod
    def rational(
        cls,
        builder: Callable,
        parameters: Mapping[str, Sequence[float]],
        nominal: Mapping[str, float] | None = None,
        spacing: str | Mapping[str, str] = "linear",
        name: str = "P",
    ) -> ParametricPlant:
        """A rational family ``P(s) = num(s)/den(s)`` from its coefficients.

        Parameters
        ----------
        builder : callable
            ``builder(**params) -> (num, den)``: the numerator and denominator coefficients,
            highest power first, each entry a number or an array that broadcasts over the
            parameter arrays, e.g. ``lambda k, a: ([k * a], [1, a, 0])`` for
            ``k a/(s(s + a))``. It is called with the parameters as numpy arrays (use numpy
            functions, ``np.sqrt`` rather than ``math.sqrt``).
        parameters, nominal, spacing, name
            As for :class:`ParametricPlant`.

        Returns
        -------
        ParametricPlant
            A plant whose response is evaluated by Horner's rule over (frequencies ×
            samples) from the coefficients, and whose :meth:`coefficients` give every
            member's polynomials.

        Raises
        ------
        ValueError
            As for :class:`ParametricPlant`; and a builder that does not take the parameters
            by name, is not vectorised (naming the parameter it fails on), or does not return
            two non-empty sequences of real coefficients, each a number or an array that
            broadcasts over the samples; or a denominator that vanishes at the nominal
            member. The builder is called at construction with the nominal values and with
            a small vector of samples.

        Examples
        --------
        >>> plant = ParametricPlant.rational(lambda k, a: ([k * a], [1, a, 0]),
        ...                                  {"k": (1, 10), "a": (1, 10)})
        >>> num, den = plant.coefficients(plant.grid(3))
        >>> num.shape, den.shape
        ((9, 1), (9, 3))
        """
        V.callable_arg(builder, "builder", "builder(**params) -> (num, den)")
        plant = cls.__new__(cls)
        plant._set_box(parameters, nominal, spacing, name)
        check_builder(builder, plant.names, plant._probes())
        plant.builder = builder
        plant.response = rational_response(builder, plant.names)
        return plant

    @classmethod
    def from_element(cls, element, nominal: Mapping[str, float] | None = None, **kw):
        """The rational family ``a/(s(s+b))`` of one of the paper's 2×2 plant elements.

        Parameters
        ----------
        element : qftlab.paper.ElementInterval
            Or any object with ``name``, ``a = (lo, hi)`` (the gain, output unit per input
            unit per s²) and ``b = (lo, hi)`` (the pole, rad/s).
        nominal : mapping, optional
            Nominal ``{"a": ..., "b": ...}``; default the centre of the box (the same
            default as :class:`ParametricPlant`, ``element.nominal``).
        **kw
            Passed to :meth:`rational`; ``spacing`` defaults to linear in ``a`` and
            logarithmic in ``b`` (the pole spans three decades, and a linear grid would put
            almost every sample where the phase hardly changes).

        Returns
        -------
        ParametricPlant
            Built by :meth:`rational` from :func:`integrator_lag`.
        """
        if not all(hasattr(element, attr) for attr in ("name", "a", "b")):
            raise TypeError("element must be an element interval with name, a = (lo, hi) and "
                            "b = (lo, hi), e.g. a qftlab.paper.ElementInterval; got "
                            f"{type(element).__name__}")
        kw.setdefault("name", V.string(element.name, "element.name"))
        b_lo, b_hi = _check_interval("b", element.b)
        log_b = b_lo > 0 or b_hi < 0
        kw.setdefault("spacing", {"a": "linear", "b": "log" if log_b else "linear"})
        return cls.rational(integrator_lag, {"a": element.a, "b": element.b}, nominal=nominal,
                            **kw)

    @classmethod
    def from_transfer_function(
        cls,
        builder: Callable[..., control.TransferFunction],
        parameters: Mapping[str, Sequence[float]],
        nominal: Mapping[str, float] | None = None,
        **kw,
    ):
        """A rational family from a function that builds a ``control.TransferFunction``.

        Parameters
        ----------
        builder : callable
            ``builder(**params) -> control.TransferFunction`` (SISO) for scalar parameters,
            e.g. ``lambda k, a: control.tf([k * a], [1, a, 0])``.
        parameters, nominal, **kw
            As for :meth:`rational`.

        Returns
        -------
        ParametricPlant
            A rational plant (:meth:`rational`) whose coefficient builder calls ``builder``
            once per distinct parameter sample (cached) and pads the coefficients of every
            member to a common length.
        """
        V.callable_arg(builder, "builder", "builder(**params) -> control.TransferFunction")
        V.mapping(parameters, "parameters", "a mapping of parameter name -> (lo, hi)")
        names = list(parameters)
        try:
            inspect.signature(builder).bind(**dict.fromkeys(names, 1.0))
        except TypeError as exc:
            raise ValueError(f"builder must accept the parameters {names} by name: {exc}") from exc
        except ValueError:  # no signature to inspect (a builtin); the call checks it
            pass
        kw.setdefault("name", "P")
        return cls.rational(TransferFunctionBuilder(builder, names), parameters,
                            nominal=nominal, **kw)

    # ------------------------------------------------------------------ properties
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.parameters)

    @property
    def has_coefficients(self) -> bool:
        """Whether the plant knows its polynomial coefficients (built by :meth:`rational`)."""
        return self.builder is not None

    @property
    def uncertain(self) -> tuple[str, ...]:
        """Names of the parameters whose interval has non-zero width."""
        return tuple(k for k, (lo, hi) in self.parameters.items() if hi > lo)

    def __repr__(self) -> str:
        box = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in self.parameters.items())
        return f"ParametricPlant({self.name}: {box})"

    def describe(self) -> dict:
        """JSON- and table-friendly description: name, interval, nominal, spacing."""
        out: dict = {"plant": self.name}
        for k, (lo, hi) in self.parameters.items():
            out[f"{k}_lo"] = lo
            out[f"{k}_hi"] = hi
            out[f"{k}_nominal"] = self.nominal[k]
            out[f"{k}_spacing"] = self.spacing[k]
        return out

    # ------------------------------------------------------------------ sampling
    def _counts(self, n) -> dict[str, int]:
        if isinstance(n, Mapping):
            unknown = set(n) - set(self.parameters)
            if unknown:
                raise ValueError(f"n names unknown parameters {sorted(unknown)}")
            counts = {
                k: V.integer(n.get(k, 1 if k not in self.uncertain else 11), f"n[{k!r}]")
                for k in self.names
            }
        else:
            n = V.integer(n, "n")
            counts = {k: (n if k in self.uncertain else 1) for k in self.names}
        for k, c in counts.items():
            if c < 1:
                raise ValueError(f"parameter {k!r}: number of samples must be >= 1, got {c}")
            if k in self.uncertain and c < 2:
                raise ValueError(f"parameter {k!r}: an uncertain parameter needs n >= 2 samples")
        if float(np.prod([float(c) for c in counts.values()])) > MAX_SAMPLES:
            raise ValueError(f"n gives more than {MAX_SAMPLES} grid samples; use a smaller n")
        return counts

    def _spacings(self, spacing) -> dict[str, str]:
        if spacing is None:
            return dict(self.spacing)
        if isinstance(spacing, str):
            spacing = dict.fromkeys(self.names, spacing)
        V.mapping(spacing, "spacing", "'linear', 'log' or a mapping of parameter -> spacing")
        unknown = set(spacing) - set(self.names)
        if unknown:
            raise ValueError(f"spacing names unknown parameters {sorted(unknown)}")
        out = {k: spacing.get(k, self.spacing[k]) for k in self.names}
        for k, sp in out.items():
            V.choice(sp, f"parameter {k!r}: spacing", _SPACINGS)
        return out

    def axis(self, name: str, n: int, spacing: str | None = None) -> np.ndarray:
        """``n`` values of one parameter across its interval."""
        V.string(name, "name")
        if name not in self.parameters:
            raise ValueError(f"unknown parameter {name!r}; the plant has {list(self.names)}")
        lo, hi = self.parameters[name]
        sp = self._spacings(None if spacing is None else {name: spacing})[name]
        n = V.integer(n, "n")
        if n > MAX_SAMPLES:
            raise ValueError(f"n must be at most {MAX_SAMPLES} samples, got {n}")
        return _spaced(name, lo, hi, n, sp)

    def grid(self, n: int | Mapping[str, int] = 11, spacing=None) -> ParameterSamples:
        """Tensor grid of the parameter box.

        Parameters
        ----------
        n : int or mapping of str -> int
            Samples per uncertain parameter (fixed parameters always get one).
        spacing : str or mapping, optional
            ``"linear"`` or ``"log"`` per parameter; default the plant's spacing.

        Returns
        -------
        ParameterSamples
            ``kind="grid"``, C-ordered over the parameters; with exactly two uncertain
            parameters, :attr:`ParameterSamples.boundary` traces the box boundary.
        """
        counts = self._counts(n)
        sp = self._spacings(spacing)
        _warn_budget(int(np.prod([counts[k] for k in self.names])), f"plant.grid(n={n!r})")
        return self._grid(counts, sp)

    def _grid(self, counts: dict[str, int], sp: dict[str, str]) -> ParameterSamples:
        """:meth:`grid` of checked counts and spacings (no budget warning: the callers warn
        for what they return)."""
        axes = [self.axis(k, counts[k], sp[k]) for k in self.names]
        mesh = np.meshgrid(*axes, indexing="ij")
        values = {k: m.ravel() for k, m in zip(self.names, mesh, strict=True)}
        shape = tuple(len(a) for a in axes)
        boundary = None
        varying = [i for i, c in enumerate(shape) if c > 1]
        if len(varying) == 2:
            idx = np.arange(int(np.prod(shape))).reshape(shape)
            idx2 = idx.reshape(shape[varying[0]], shape[varying[1]])
            boundary = np.concatenate(
                [idx2[:, 0], idx2[-1, 1:], idx2[-2::-1, -1], idx2[0, -2:0:-1]]
            )
        return ParameterSamples(
            values, "grid", boundary, shape, {"n": counts, "spacing": sp}
        )

    def edges(self, n: int = 21, spacing=None) -> ParameterSamples:
        """Points on every 1-D edge of the parameter box (``n`` per edge, corners shared).

        With two uncertain parameters the result is the closed boundary of the box, in
        order, and :attr:`ParameterSamples.boundary` is set.
        """
        sp = self._spacings(spacing)
        unc = self.uncertain
        n = V.integer(n, "n")
        if n < 2:
            raise ValueError(f"n must be >= 2 samples per edge, got {n}")
        if n > MAX_SAMPLES:
            raise ValueError(f"n must be at most {MAX_SAMPLES} samples per edge, got {n}")
        if not unc:
            return self.points({k: [v[0]] for k, v in self.parameters.items()})
        d = len(unc)
        _warn_budget(2**d + d * 2 ** (d - 1) * (n - 2), f"plant.edges(n={n})")
        if len(unc) == 2:
            g = self._grid(self._counts({k: (int(n) if k in unc else 1) for k in self.names}),
                           sp)
            keep = g.boundary
            values = {k: v[keep] for k, v in g.values.items()}
            return ParameterSamples(
                values, "edges", np.arange(keep.size), None, {"n": int(n), "spacing": sp}
            )
        rows = []
        for free in unc:
            others = [k for k in unc if k != free]
            line = self.axis(free, n, sp[free])
            for corner in itertools.product(*[self.parameters[k] for k in others]):
                block = {k: np.full(line.size, self.parameters[k][0]) for k in self.names}
                block[free] = line
                for k, v in zip(others, corner, strict=True):
                    block[k] = np.full(line.size, v)
                rows.append(np.column_stack([block[k] for k in self.names]))
        arr = np.unique(np.vstack(rows), axis=0)
        values = {k: arr[:, i] for i, k in enumerate(self.names)}
        return ParameterSamples(values, "edges", None, None, {"n": int(n), "spacing": sp})

    def corners(self) -> ParameterSamples:
        """The ``2**n_uncertain`` corners of the parameter box."""
        n = 2 ** len(self.uncertain)
        if n > MAX_SAMPLES:
            raise ValueError(f"the box has {n} corners, more than {MAX_SAMPLES}; fix some "
                             "parameters or sample it with plant.random(n)")
        _warn_budget(n, "plant.corners()")
        combos = np.array(list(itertools.product(*[self.parameters[k] for k in self.names])))
        arr = np.unique(combos, axis=0)
        return ParameterSamples({k: arr[:, i] for i, k in enumerate(self.names)}, "corners")

    def random(self, n: int = 200, seed: int = 0, spacing=None) -> ParameterSamples:
        """``n`` seeded random points, uniform (or log-uniform where spacing is ``"log"``)."""
        n = V.integer(n, "n", minimum=1)
        if n > MAX_SAMPLES:
            raise ValueError(f"n must be at most {MAX_SAMPLES} samples, got {n}")
        seed = V.integer(seed, "seed", minimum=0)
        sp = self._spacings(spacing)
        _warn_budget(int(n), f"plant.random(n={n})")
        rng = np.random.default_rng(seed)
        values = {}
        for k, (lo, hi) in self.parameters.items():
            u = rng.random(int(n))
            if sp[k] == "log" and hi > lo:
                _spaced(k, lo, hi, 2, "log")  # validates the sign
                values[k] = np.sign(lo) * np.exp(
                    np.log(abs(lo)) + u * (np.log(abs(hi)) - np.log(abs(lo)))
                )
            else:
                values[k] = lo + u * (hi - lo)
        return ParameterSamples(values, "random", None, None, {"seed": int(seed), "spacing": sp})

    def points(self, values: Mapping[str, Sequence[float]], boundary=None) -> ParameterSamples:
        """Explicit parameter points (checked to lie in the box).

        Parameters
        ----------
        values : mapping of str -> sequence of float
            Equal-length sequences, one per parameter.
        boundary : sequence of int, optional
            Indices of the points that trace the box boundary in order (for outlines).
        """
        V.mapping(values, "values", "a mapping of parameter name -> sequence of values")
        missing = set(self.names) - set(values)
        if missing:
            raise ValueError(f"points must give every parameter; missing {sorted(missing)}")
        unknown = set(values) - set(self.names)
        if unknown:
            raise ValueError(f"values names unknown parameters {sorted(unknown)}")
        vals = {}
        for k in self.names:
            v = np.atleast_1d(
                V.real_array(values[k], f"values[{k!r}]", allow_nan=True, nonempty=False)
            )
            if v.ndim != 1:
                raise ValueError(f"values[{k!r}] must be 1-D, got shape {v.shape}")
            lo, hi = self.parameters[k]
            if not np.all(np.isfinite(v)):
                raise ValueError(f"parameter {k!r}: sample values must be finite")
            tol = 1e-12 * max(1.0, abs(lo), abs(hi))
            if np.any(v < lo - tol) or np.any(v > hi + tol):
                raise ValueError(f"parameter {k!r}: sample values outside [{lo}, {hi}]")
            vals[k] = v
        if len({v.size for v in vals.values()}) != 1:
            raise ValueError("values must give the same number of points for every parameter")
        _warn_budget(int(next(iter(vals.values())).size), "plant.points(values)")
        b = None if boundary is None else V.real_array(boundary, "boundary", ndim=1)
        return ParameterSamples(vals, "points", b)

    def _from_unit(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Parameter values of unit points ``u`` ``(n, n_uncertain)`` (columns in
        :attr:`uncertain` order): linear across each interval, or linear in ``log|p|`` for
        a log-spaced parameter; the ends map exactly to the interval's ends."""
        n = u.shape[0]
        out = {k: np.full(n, lo) for k, (lo, hi) in self.parameters.items()}
        for j, k in enumerate(self.uncertain):
            lo, hi = self.parameters[k]
            t = u[:, j]
            if self.spacing[k] == "log":
                v = np.sign(lo) * np.exp(np.log(abs(lo)) + t * (np.log(abs(hi)) - np.log(abs(lo))))
            else:
                v = lo + t * (hi - lo)
            out[k] = np.where(t <= 0.0, lo, np.where(t >= 1.0, hi, v))
        return out

    def default_samples(self, omega, tol_db: float = DEFAULT_TOL_DB,
                        tol_deg: float = DEFAULT_TOL_DEG, seed: int = 0,
                        max_points: int = POINT_BUDGET) -> ParameterSamples:
        """The default sampling of the box for templates at ``omega``: by the number of
        uncertain parameters, refined until the template outline stops moving.

        The rule, with ``d`` uncertain parameters and the box in unit coordinates (each
        interval mapped to [0, 1], linearly or, for a log-spaced parameter, linearly in
        ``log|p|``):

        * every edge of the box (``d·2^(d-1)`` edges; for ``d`` = 1 the interval, for
          ``d`` = 2 the closed boundary) starts with 11 equally spaced samples (5 for
          ``d > FULL_GRID_PARAMETERS``) and is refined by halving: a segment between
          neighbouring samples is split until, at every design frequency, its ends are at
          most ``tol_db`` dB and ``tol_deg`` degrees apart in the Nichols plane and its
          midpoint lies within a quarter of those tolerances of the chord (inserting it
          would move the outline by less than that), or it is shorter than ``2**-20`` of
          the edge;
        * ``d`` ≤ :data:`FULL_GRID_PARAMETERS` (3): plus the full 11-point grid of the box
          (for ``d`` = 2 its interior 9 × 9; the refined edges contain the grid's boundary
          points, so the sampling contains ``plant.grid(11)``). For ``d`` = 2 the refined
          boundary is the sampling's :attr:`ParameterSamples.boundary` polygon, and the
          bound engine uses the outline method on it;
        * ``d`` > 3: plus the ``2^d`` corners (edge ends) and seeded uniform interior points
          in batches of ``32·d``, ``64·d``, ... (``numpy.random.default_rng(seed)``), added
          until a batch no longer moves the convex outline of any template (its support
          function in 32 directions, in the units of the tolerances) outwards by more than
          one tolerance;
        * ``d`` ≥ 3: then a support ascent: at every design frequency, for each of 256
          directions of the Nichols plane, the sample farthest out is moved along one
          parameter at a time (steps from 1/8 of the interval down to ``2**-16``) while that
          moves it farther out; the moves are added as samples. They reach the convex outline
          where it is made by a fold of a face or of the interior of the box rather than by
          its edges (on the 5-parameter DC motor of ``tests/test_literature_dc_motor.py`` such
          a fold moves the bounds by about 0.2 dB). The bound engine uses every sample
          (``method="points"``, reduced exactly to each template's boundary region).

        The edges carry the template's outline wherever it is the image of the box's edges
        (for example when each parameter enters one factor of the plant); the interior
        batches and the ascent catch a convex part of the outline made inside the box. A
        concave part of the outline made inside the box is sampled only at the density of
        the interior points.

        Parameters
        ----------
        omega : array_like
            Design frequencies in rad/s (positive).
        tol_db : float
            Outline tolerance in dB (default 0.25 dB): the largest magnitude step between
            neighbouring edge samples. On the textbook problem ``k·a/(s(s+a))`` the exact
            margin of the published loop at 100 rad/s is then 6.5753 dB, against 6.5752 dB
            by brute force over a 401 × 401 box (the 11 × 11 grid gave 6.5938 dB).
        tol_deg : float
            Outline tolerance in degrees (default 0.5°): the largest phase step.
        seed : int
            Seed of the interior points (``d`` > 3); the sampling is deterministic.
        max_points : int
            Sample budget (default :data:`POINT_BUDGET`): refinement stops there and a
            :class:`PointBudgetWarning` names the size and the tolerance not reached.

        Returns
        -------
        ParameterSamples
            ``kind="adaptive"``; :meth:`ParameterSamples.describe` gives the rule, the
            tolerances, the numbers of edge, grid and interior samples, the refinement
            rounds and whether the tolerance was met.

        Raises
        ------
        ValueError
            Bad frequencies or tolerances, or a member whose response is not finite or is
            zero at a design frequency (a pole or zero on the imaginary axis).
        """
        w = check_frequencies(omega)
        tol_db = V.real(tol_db, "tol_db", positive=True, unit="(dB)")
        tol_deg = V.real(tol_deg, "tol_deg", positive=True, unit="(degrees)")
        seed = V.integer(seed, "seed", minimum=0)
        max_points = V.integer(max_points, "max_points", minimum=2)
        if max_points > MAX_SAMPLES:
            raise ValueError(f"max_points must be at most {MAX_SAMPLES} samples, got "
                             f"{max_points}")
        unc = self.uncertain
        d = len(unc)
        meta = {"rule": RULES[min(d, 4)], "n_uncertain": d, "tol_db": tol_db,
                "tol_deg": tol_deg, "seed": seed, "spacing": dict(self.spacing)}
        if d == 0:
            values = {k: np.array([lo]) for k, (lo, _) in self.parameters.items()}
            return ParameterSamples(values, "adaptive", None, None,
                                    {**meta, "converged": True})
        evaluate, evaluate_at = self._unit_evaluators(w)
        u, boundary, info = unit_samples(evaluate, self.nominal_response(w), d, tol_db,
                                         tol_deg, max_points, seed, evaluate_at)
        meta.update(info)
        if not info["converged"]:
            warnings.warn(
                f"plant.default_samples stopped at {u.shape[0]} samples (max_points="
                f"{max_points}) before the outline tolerance ({tol_db:g} dB, {tol_deg:g} deg) "
                f"was met ({info['unmet']}); raise max_points or the tolerances",
                PointBudgetWarning, stacklevel=2)
        return ParameterSamples(self._from_unit(u), "adaptive", boundary, None, meta)

    def _unit_evaluators(self, w: np.ndarray):
        """``evaluate(u)``: responses ``(n_omega, n)`` of unit points; ``evaluate_at(u, i)``:
        responses ``(n,)`` of unit points each at its own frequency ``w[i]``. Both check the
        responses finite and non-zero (the error names the member and the frequency)."""

        def check(out, values, wj):
            bad = ~np.isfinite(out) | (out == 0)
            if bad.any():
                j = np.argwhere(bad)[0]
                point = {k: float(values[k][j[-1]]) for k in self.names}
                what = "not finite" if not np.isfinite(out[tuple(j)]) else "zero"
                raise ValueError(
                    f"plant response is {what} at omega={wj(j):g} rad/s for parameters "
                    f"{point}; move the design frequency or the parameter interval")
            return out

        def evaluate(u: np.ndarray) -> np.ndarray:
            values = self._from_unit(u)
            return check(self._evaluate(w, values), values, lambda j: w[j[0]])

        def evaluate_at(u: np.ndarray, i: np.ndarray) -> np.ndarray:
            values = self._from_unit(u)
            s = 1j * w[i][None, :]
            params = {k: np.asarray(values[k], dtype=float)[None, :] for k in self.names}
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                out = np.broadcast_to(np.asarray(self.response(s, **params)).astype(complex),
                                      (1, i.size))[0]
            return check(out, values, lambda j: w[i[j[-1]]])

        return evaluate, evaluate_at

    # ------------------------------------------------------------------ responses
    def _evaluate(self, omega: np.ndarray, values: Mapping[str, np.ndarray]) -> np.ndarray:
        s = 1j * omega[:, None]
        params = {k: np.asarray(values[k], dtype=float)[None, :] for k in self.names}
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = np.asarray(self.response(s, **params))
        if out.dtype.kind not in "biufc":
            raise TypeError(f"response must return complex numbers, got an array of {out.dtype}")
        n = next(iter(params.values())).shape[1]
        try:
            return np.broadcast_to(out.astype(complex), (omega.size, n)).copy()
        except ValueError:
            raise ValueError(
                f"response returned shape {out.shape}; it must broadcast s (n_omega, 1) against "
                f"the parameters (1, n_samples) to ({omega.size}, {n})"
            ) from None

    def freqresp(self, omega, samples: ParameterSamples | None = None,
                 check_finite: bool = True) -> np.ndarray:
        """Frequency response of the family.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s, positive and finite.
        samples : ParameterSamples, optional
            Parameter points; default :meth:`default_samples` at ``omega``.
        check_finite : bool
            Raise on a response that is not finite (default); ``False`` returns it as it is
            (for callers that report the sample in their own terms).

        Returns
        -------
        numpy.ndarray
            Complex array ``(n_omega, n_samples)``.

        Raises
        ------
        ValueError
            Bad frequencies, or a sample whose response is not finite (e.g. a pole on the
            imaginary axis at a design frequency).
        """
        w = check_frequencies(omega)
        if samples is None:
            samples = self.default_samples(w)
        check_samples(samples)
        self._check_names(samples)
        V.instance(check_finite, (bool, np.bool_), "check_finite", "True or False")
        out = self._evaluate(w, samples.values)
        bad = ~np.isfinite(out)
        if check_finite and bad.any():
            i, j = np.argwhere(bad)[0]
            point = {k: float(samples.values[k][j]) for k in self.names}
            raise ValueError(
                f"plant response is not finite at omega={w[i]:g} rad/s for parameters {point}; "
                "move the design frequency or the parameter interval"
            )
        return out

    def nominal_response(self, omega) -> np.ndarray:
        """Frequency response of the nominal member, complex ``(n_omega,)``."""
        w = check_frequencies(omega)
        out = self._evaluate(w, {k: np.array([v]) for k, v in self.nominal.items()})[:, 0]
        if not np.all(np.isfinite(out)):
            raise ValueError("nominal plant response is not finite at some design frequency")
        return out

    def with_nominal(self, nominal: Mapping[str, float]) -> ParametricPlant:
        """The same family with another nominal member (rational if this one is)."""
        V.mapping(nominal, "nominal", "a mapping of parameter name -> value")
        if self.builder is not None:
            return ParametricPlant.rational(self.builder, self.parameters, nominal=nominal,
                                            spacing=self.spacing, name=self.name)
        return ParametricPlant(
            self.response, self.parameters, nominal=nominal, spacing=self.spacing, name=self.name
        )

    # ------------------------------------------------------------------ coefficients
    def coefficients(self, samples: ParameterSamples) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients of every sampled member.

        Parameters
        ----------
        samples : ParameterSamples
            Parameter points of this plant (e.g. ``plant.grid(41)``).

        Returns
        -------
        num, den : numpy.ndarray
            ``(n_samples, k_num)`` and ``(n_samples, k_den)``, highest power first.

        Raises
        ------
        ValueError
            The plant was built from a response function (no coefficients; build it with
            :meth:`rational`), or the samples have other parameters.
        """
        self._need_coefficients()
        check_samples(samples)
        self._check_names(samples)
        params = {k: np.asarray(samples.values[k], dtype=float) for k in self.names}
        return stack_coefficients(self.builder, params, len(samples))

    def nominal_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients ``(k_num,)``, ``(k_den,)`` of the nominal
        member, highest power first (a rational plant only, see :meth:`coefficients`)."""
        self._need_coefficients()
        num, den = stack_coefficients(
            self.builder, {k: np.array([v], dtype=float) for k, v in self.nominal.items()}, 1)
        return num[0], den[0]

    def _need_coefficients(self) -> None:
        if self.builder is None:
            raise ValueError(
                f"plant {self.name!r} was built from a response function and has no polynomial "
                "coefficients, which closed-loop poles, the automatic design and step responses "
                "need; build it with ParametricPlant.rational(builder, parameters), e.g. "
                "ParametricPlant.rational(lambda k, a: ([k * a], [1, a, 0]), "
                "{'k': (1, 10), 'a': (1, 10)})"
            )

    def _check_names(self, samples: ParameterSamples) -> None:
        if set(samples.names) != set(self.names):
            raise ValueError(
                f"samples have parameters {sorted(samples.names)}, the plant {sorted(self.names)}"
            )


def integrator_lag(a, b):
    """Coefficients ``([a], [1, b, 0])`` of the element ``a/(s(s + b))`` (highest power first).

    The builder of :meth:`ParametricPlant.from_element`, for :meth:`ParametricPlant.rational`:
    ``a`` is the gain (output unit per input unit per s²), ``b`` the pole (rad/s); both may be
    arrays over the samples.
    """
    return [a], [1.0, b, 0.0]


def check_samples(samples, name: str = "samples") -> ParameterSamples:
    """``samples`` itself if it is :class:`ParameterSamples`, else a ``TypeError``."""
    if not isinstance(samples, ParameterSamples):
        raise TypeError(
            f"{name} must be ParameterSamples (e.g. plant.grid(41), plant.edges(21)), "
            f"got {type(samples).__name__}"
        )
    return samples

"""Uncertain parametric plant families.

A :class:`ParametricPlant` is a SISO plant ``P(s; p1, p2, ...)`` whose parameters lie in
closed intervals. It is defined by a *vectorised* response function ``f(s, **params)`` that
broadcasts ``s`` against the parameter arrays, so that the frequency response of a whole
family at many frequencies is one numpy expression:

>>> plant = ParametricPlant(lambda s, a, b: a / (s * (s + b)),
...                         {"a": (0.62, 1.1), "b": (0.01, 30.0)},
...                         nominal={"a": 0.62, "b": 0.01}, spacing={"b": "log"})
>>> samples = plant.grid(n=41)
>>> plant.freqresp([0.7, 2.0], samples).shape
(2, 1681)

Samplings of the parameter box (:class:`ParameterSamples`): a tensor grid with linear or
log spacing per parameter, the box's edges (every 1-D edge of the box, the usual QFT choice
for the template boundary), the corners, seeded random points, or explicit points.
Frequencies are in rad/s throughout.
"""

from __future__ import annotations

import inspect
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from . import _validate as V

__all__ = ["ParameterSamples", "ParametricPlant", "check_frequencies"]

_SPACINGS = ("linear", "log")
#: Largest sampling of a parameter box accepted (a response array of this many samples at a
#: few frequencies already takes gigabytes).
MAX_SAMPLES = 10**7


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
        V._as_array(omega, name, float, "frequencies in rad/s (a 1-D array of positive numbers)")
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
        ``"grid"``, ``"edges"``, ``"corners"``, ``"random"`` or ``"points"``.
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
        V.choice(self.kind, "kind", ("grid", "edges", "corners", "random", "points"))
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
    """An uncertain SISO plant family with interval parameters.

    Parameters
    ----------
    response : callable
        ``response(s, **params) -> complex array``; must broadcast ``s`` (complex, rad/s)
        against the parameter arrays (numpy ufuncs do this for free).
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

    Raises
    ------
    ValueError
        Reversed, empty or non-finite intervals, a nominal outside the box, an unknown
        spacing; each message names the parameter.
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
        V.mapping(parameters, "parameters", "a mapping of parameter name -> (lo, hi)")
        if not parameters:
            raise ValueError("parameters must name at least one parameter interval")
        self.response = response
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

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_element(cls, element, nominal: Mapping[str, float] | None = None, **kw):
        """The family ``a/(s(s+b))`` of one of the paper's 2×2 plant elements.

        Parameters
        ----------
        element : qftlab.paper.ElementInterval
            Gives ``name``, ``a = (lo, hi)`` in rad/(N·m·s²) and ``b = (lo, hi)`` in rad/s.
        nominal : mapping, optional
            Nominal ``{"a": ..., "b": ...}``; default the centre of the box,
            ``element.nominal`` (the same default as :class:`ParametricPlant`).
        **kw
            Passed to the constructor; ``spacing`` defaults to linear in ``a`` and
            logarithmic in ``b`` (the pole spans three decades, and a linear grid would put
            almost every sample where the phase hardly changes).
        """
        from .paper import ElementInterval

        V.instance(element, ElementInterval, "element", "a qftlab.paper.ElementInterval")
        log_b = element.b[0] > 0 or element.b[1] < 0
        kw.setdefault("spacing", {"a": "linear", "b": "log" if log_b else "linear"})
        kw.setdefault("name", element.name)
        return cls(
            lambda s, a, b: a / (s * (s + b)),
            {"a": element.a, "b": element.b},
            nominal=element.nominal if nominal is None else nominal,
            **kw,
        )

    @classmethod
    def from_transfer_function(
        cls,
        builder: Callable[..., control.TransferFunction],
        parameters: Mapping[str, Sequence[float]],
        nominal: Mapping[str, float] | None = None,
        **kw,
    ):
        """A family from a function that builds a ``control.TransferFunction``.

        Parameters
        ----------
        builder : callable
            ``builder(**params) -> control.TransferFunction`` (SISO) for scalar parameters,
            e.g. ``lambda k, a: control.tf([k * a], [1, a, 0])``.
        parameters, nominal, **kw
            As for :class:`ParametricPlant`.

        Notes
        -----
        The builder is called once per distinct parameter sample to collect polynomial
        coefficients (cached); the frequency response itself is evaluated by a vectorised
        Horner scheme over (frequencies × samples).
        """
        V.callable_arg(builder, "builder", "builder(**params) -> control.TransferFunction")
        V.mapping(parameters, "parameters", "a mapping of parameter name -> (lo, hi)")
        sig = inspect.signature(builder)
        names = list(parameters)
        try:
            sig.bind(**dict.fromkeys(names, 1.0))
        except TypeError as exc:
            raise ValueError(f"builder must accept the parameters {names} by name: {exc}") from exc
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def coefficients(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = flat.tobytes()
            if key not in cache:
                nums, dens = [], []
                for row in flat:
                    tf = builder(**dict(zip(names, map(float, row), strict=True)))
                    if not isinstance(tf, control.TransferFunction) or tf.ninputs != 1 or (
                        tf.noutputs != 1
                    ):
                        raise TypeError("builder must return a SISO control.TransferFunction")
                    num, den = control.tfdata(tf)
                    nums.append(np.atleast_1d(np.squeeze(num[0][0])).astype(float))
                    dens.append(np.atleast_1d(np.squeeze(den[0][0])).astype(float))
                width_n = max(map(len, nums))
                width_d = max(map(len, dens))
                num_arr = np.array([np.pad(c, (width_n - len(c), 0)) for c in nums])
                den_arr = np.array([np.pad(c, (width_d - len(c), 0)) for c in dens])
                if len(cache) > 32:
                    cache.clear()
                cache[key] = (num_arr, den_arr)
            return cache[key]

        def response(s, **params):
            arrays = np.broadcast_arrays(*[np.asarray(params[k], dtype=float) for k in names])
            pshape = arrays[0].shape
            flat = np.column_stack([a.ravel() for a in arrays])
            num, den = coefficients(flat)
            # coefficient-major arrays broadcast against s; Horner evaluation
            num = num.T.reshape((num.shape[1],) + pshape)
            den = den.T.reshape((den.shape[1],) + pshape)
            s = np.asarray(s, dtype=complex)
            n = np.zeros(np.broadcast_shapes(s.shape, pshape), complex)
            d = np.zeros_like(n)
            for c in num:
                n = n * s + c
            for c in den:
                d = d * s + c
            return n / d

        kw.setdefault("name", "P")
        return cls(response, parameters, nominal=nominal, **kw)

    # ------------------------------------------------------------------ properties
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.parameters)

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
        if len(unc) == 2:
            g = self.grid({k: (int(n) if k in unc else 1) for k in self.names}, sp)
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
        combos = np.array(list(itertools.product(*[self.parameters[k] for k in self.names])))
        arr = np.unique(combos, axis=0)
        return ParameterSamples({k: arr[:, i] for i, k in enumerate(self.names)}, "corners")

    def random(self, n: int = 200, seed: int = 0, spacing=None) -> ParameterSamples:
        """``n`` seeded random points, uniform (or log-uniform where spacing is ``"log"``)."""
        n = V.integer(n, "n", minimum=1)
        if n > MAX_SAMPLES:
            raise ValueError(f"n must be at most {MAX_SAMPLES} samples, got {n}")
        seed = V.integer(seed, "seed", minimum=0)
        rng = np.random.default_rng(seed)
        sp = self._spacings(spacing)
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
        b = None if boundary is None else V.real_array(boundary, "boundary", ndim=1)
        return ParameterSamples(vals, "points", b)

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

    def freqresp(self, omega, samples: ParameterSamples | None = None) -> np.ndarray:
        """Frequency response of the family.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s, positive and finite.
        samples : ParameterSamples, optional
            Parameter points; default a grid with 11 points per uncertain parameter.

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
            samples = self.grid()
        _check_samples(samples)
        if set(samples.names) != set(self.names):
            raise ValueError(
                f"samples have parameters {sorted(samples.names)}, the plant {sorted(self.names)}"
            )
        out = self._evaluate(w, samples.values)
        bad = ~np.isfinite(out)
        if bad.any():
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
        """The same family with another nominal member."""
        V.mapping(nominal, "nominal", "a mapping of parameter name -> value")
        return ParametricPlant(
            self.response, self.parameters, nominal=nominal, spacing=self.spacing, name=self.name
        )


def _check_samples(samples, name: str = "samples") -> None:
    if not isinstance(samples, ParameterSamples):
        raise TypeError(
            f"{name} must be ParameterSamples (e.g. plant.grid(41), plant.edges(21)), "
            f"got {type(samples).__name__}"
        )

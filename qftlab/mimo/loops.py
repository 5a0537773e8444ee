"""Loop-by-loop design of a diagonal controller for an uncertain square plant.

Two methods of MIMO QFT, both as rational SISO families that the engine (templates, bounds,
:func:`qftlab.design.optimal_controller`) designs on like any other plant:

* **Non-sequential** (Horowitz): loop ``i`` is designed on its equivalent plant
  ``q_ii = 1/[P⁻¹]_ii`` (:func:`equivalent_plant`), the other loops' coupling entering as a
  disturbance that the cross-coupling bounds (:func:`~qftlab.mimo.coupling_bounds`) limit.
  Every loop is designed independently of the others' controllers.
* **Sequential**: loop ``i`` is closed first, then loop ``j`` is designed on the plant that
  loop ``i`` leaves it (:func:`sequential_plant`): for a 2 × 2 plant
  ``p_jj − p_ji p_ij g_i/(1 + g_i p_ii)``, exact for the closed first loop.

A family of the engine is a :class:`~qftlab.plant.ParametricPlant` over parameters; the matrix
samples of a :class:`~qftlab.mimo.PlantMatrix` are correlated points, not a box, so the
plants built here have one parameter, ``sample`` (the index of the matrix sample, a number
in ``[0, n_samples − 1]`` rounded to the nearest sample), and their samples are every matrix
sample (:func:`loop_family`). Their coefficients come from the elements' polynomials by
batched polynomial arithmetic; common factors ``s^m`` of numerator and denominator (the
integrators of the elements) are cancelled exactly, other common factors are kept (they are
cancellations of the element denominators, which the 2 × 2 closed-loop check
:func:`~qftlab.mimo.robustly_stable` sees without them).

:func:`design_loops` runs either method for every loop and returns the designs with the
plants they were made on. Frequencies are in rad/s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .. import _validate as V
from .._poly import polyadd, polymul
from ..bounds import compute_all
from ..controllers import as_controller
from ..design import Design, optimal_controller
from ..plant import ParameterSamples, ParametricPlant
from ..step_choice import choose_by_steps
from ..templates import templates as make_templates
from ._shared import check_index
from .plant_matrix import PlantMatrix

__all__ = ["design_loops", "equivalent_plant", "loop_family", "sequential_plant"]


def _strip(c: np.ndarray) -> np.ndarray:
    """Drop leading coefficient columns that are zero for every sample."""
    nz = np.flatnonzero(np.any(c != 0, axis=0))
    return c[:, nz[0]:] if nz.size else c[:, -1:]


def _cancel_origin(num: np.ndarray, den: np.ndarray):
    """Divide numerator and denominator by their common power of ``s`` (per sample, then the
    smallest over the samples, so that every row keeps the same degree)."""
    def trailing(c):
        z = (c[:, ::-1] == 0)
        return np.where(z.all(axis=1), c.shape[1], np.argmin(z, axis=1))

    m = int(min(trailing(num).min(), trailing(den).min()))
    if m:
        num, den = num[:, :-m], den[:, :-m]
    return _strip(num), _strip(den)


def _name(name, default: str) -> str:
    if name is None:
        return default
    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty str or None, got {name!r}")
    return name


def _rational(P: PlantMatrix, name: str):
    if not isinstance(P, PlantMatrix):
        raise TypeError(f"{name} must be a qftlab.mimo.PlantMatrix, got {type(P).__name__}")
    if P.num is None:
        raise ValueError(f"{name} must have rational elements (every element built with "
                         "ParametricPlant.rational, or from_integrator_lag/from_elements)")
    return P.num, P.den


def _det(num, den, rows, cols):
    """Determinant of the sub-matrix ``rows × cols`` as a fraction ``(num, den)`` batched
    over the samples (Laplace expansion along the first row)."""
    if len(rows) == 1:
        return num[:, rows[0], cols[0]], den[:, rows[0], cols[0]]
    acc_n, acc_d = None, None
    for k, c in enumerate(cols):
        sub_n, sub_d = _det(num, den, rows[1:], cols[:k] + cols[k + 1:])
        t_n = polymul(num[:, rows[0], c], sub_n) * (-1.0) ** k
        t_d = polymul(den[:, rows[0], c], sub_d)
        if acc_n is None:
            acc_n, acc_d = t_n, t_d
        else:
            acc_n = polyadd(polymul(acc_n, t_d), polymul(t_n, acc_d))
            acc_d = polymul(acc_d, t_d)
        acc_n, acc_d = _cancel_origin(acc_n, acc_d)
    return acc_n, acc_d


def _family(num: np.ndarray, den: np.ndarray, P: PlantMatrix, name: str) -> ParametricPlant:
    """A rational plant over the matrix samples, indexed by the parameter ``sample``."""
    num, den = _cancel_origin(np.asarray(num, float), np.asarray(den, float))
    lead = den[:, :1]
    if np.any(lead == 0):
        raise ValueError(f"{name}: a sample's denominator loses its degree (its leading "
                         "coefficient vanishes)")
    num, den = num / lead, den / lead
    last = P.n_samples - 1

    def builder(sample):
        k = np.clip(np.rint(np.asarray(sample, dtype=float)), 0, last).astype(int)
        return ([num[k, c] for c in range(num.shape[1])],
                [den[k, c] for c in range(den.shape[1])])

    return ParametricPlant.rational(builder, {"sample": (0.0, float(last))},
                                    nominal={"sample": float(P.nominal)}, name=name)


def loop_family(plant: ParametricPlant, P: PlantMatrix) -> ParameterSamples:
    """Every matrix sample of ``P`` as samples of a plant made by :func:`equivalent_plant`
    or :func:`sequential_plant` (the parameter ``sample`` = 0, 1, ..., n_samples − 1)."""
    V.instance(plant, ParametricPlant, "plant", "a plant from equivalent_plant or "
                                                "sequential_plant")
    if not isinstance(P, PlantMatrix):
        raise TypeError(f"P must be a qftlab.mimo.PlantMatrix, got {type(P).__name__}")
    if plant.names != ("sample",):
        raise ValueError("plant must be indexed by its matrix sample (from equivalent_plant "
                         "or sequential_plant)")
    return plant.points({"sample": np.arange(P.n_samples, dtype=float)})


def equivalent_plant(P: PlantMatrix, i: int, name: str | None = None) -> ParametricPlant:
    """The equivalent plant ``q_ii = 1/[P⁻¹]_ii = det P / C_ii`` of loop ``i`` as a family.

    Parameters
    ----------
    P : PlantMatrix
        With rational elements.
    i : int
        Loop index, 0-based.
    name : str, optional
        Default ``"q11"``, ``"q22"``, ...

    Returns
    -------
    ParametricPlant
        Rational, one parameter ``sample`` (:func:`loop_family` gives its samples); its
        response at every matrix sample equals :func:`qftlab.mimo.equivalent_plants`.
    """
    num, den = _rational(P, "P")
    i = check_index(i, "i", P.n, "a loop index")
    idx = list(range(P.n))
    if P.n == 2:
        # q_ii = p_ii − p_ij p_ji / p_jj over the common denominator d_ii d_ij d_ji n_jj
        # (no factor d_jj, which the determinant route would carry along uncancelled)
        j = 1 - i
        n_ii, d_ii, n_jj, d_jj = num[:, i, i], den[:, i, i], num[:, j, j], den[:, j, j]
        n_ij, d_ij, n_ji, d_ji = num[:, i, j], den[:, i, j], num[:, j, i], den[:, j, i]
        q_n = polyadd(polymul(polymul(n_ii, n_jj), polymul(d_ij, d_ji)),
                      -polymul(polymul(n_ij, n_ji), polymul(d_ii, d_jj)))
        q_d = polymul(polymul(d_ii, n_jj), polymul(d_ij, d_ji))
    elif P.n == 1:
        q_n, q_d = num[:, 0, 0], den[:, 0, 0]
    else:
        d_n, d_d = _det(num, den, idx, idx)
        minor = [k for k in idx if k != i]
        c_n, c_d = _det(num, den, minor, minor)
        q_n, q_d = polymul(d_n, c_d), polymul(d_d, c_n)
    return _family(q_n, q_d, P, _name(name, f"q{i + 1}{i + 1}"))


def sequential_plant(P: PlantMatrix, closed: int, controller, name: str | None = None
                     ) -> ParametricPlant:
    """The plant of the other loop of a 2 × 2 plant once loop ``closed`` is closed.

    With loop ``i`` closed by ``g_i`` the remaining loop ``j`` sees
    ``p_jj − p_ji p_ij g_i/(1 + g_i p_ii)`` (exact; the first loop's closed-loop poles are
    poles of it).

    Parameters
    ----------
    P : PlantMatrix
        2 × 2, rational elements.
    closed : int
        The loop closed first, 0 or 1.
    controller : PID, FilteredPID, Rational, LagLead, SISO TransferFunction
        Its controller ``g_i`` (polynomials needed).
    name : str, optional
        Default ``"p22 | loop 1 closed"`` etc.

    Returns
    -------
    ParametricPlant
        Rational, parameter ``sample`` (:func:`loop_family`).

    Raises
    ------
    ValueError
        A plant that is not 2 × 2 (for larger plants the remaining loops form a matrix).
    """
    num, den = _rational(P, "P")
    if P.n != 2:
        raise ValueError(f"P must be 2 x 2 for the sequential plant of one loop, got "
                         f"{P.n} x {P.n}; for larger plants close the loops one at a time "
                         "and design on the remaining matrix")
    i = check_index(closed, "closed", 2, "a loop index")
    j = 1 - i
    gn, gd = as_controller(controller, "controller").coefficients()
    gn, gd = gn[None], gd[None]
    n_ii, d_ii, n_jj, d_jj = num[:, i, i], den[:, i, i], num[:, j, j], den[:, j, j]
    n_ij, d_ij, n_ji, d_ji = num[:, i, j], den[:, i, j], num[:, j, i], den[:, j, i]
    char = polyadd(polymul(gd, d_ii), polymul(gn, n_ii))         # dg d_ii + ng n_ii
    s_num = polyadd(polymul(polymul(n_jj, char), polymul(d_ji, d_ij)),
                    -polymul(polymul(polymul(n_ji, n_ij), gn), polymul(d_jj, d_ii)))
    s_den = polymul(polymul(d_jj, polymul(d_ji, d_ij)), char)
    return _family(s_num, s_den, P, _name(name, f"p{j + 1}{j + 1} | loop {i + 1} closed"))


def _specs_of(spec_sets, loops, name):
    V.mapping(spec_sets, name, "a mapping loop -> list of qftlab.specs.Spec")
    missing = [k for k in loops if k not in spec_sets]
    if missing:
        raise ValueError(f"{name} lacks the loops {missing}")
    return spec_sets


#: Most refinement passes :func:`design_loops` runs (each is a full design of every loop).
MAX_REFINE = 10


def design_loops(P: PlantMatrix, spec_sets: Mapping, omega, structures: Mapping,
                 method: str = "non-sequential", order: Sequence[int] = (0, 1),
                 first_plant: str = "element", steps: Mapping | None = None,
                 refine: int = 0, **optimiser) -> dict:
    """A diagonal controller for a square plant, loop by loop, by either MIMO QFT method.

    Parameters
    ----------
    P : PlantMatrix
        Rational elements.
    spec_sets : mapping loop -> list of Spec
        The specifications of each loop (0-based loop keys), e.g. robust stability, tracking,
        the cross-coupling bounds of :func:`~qftlab.mimo.coupling_bounds` as a
        :class:`~qftlab.specs.Sensitivity`, a load spec.
    omega : array_like
        Design frequencies, rad/s.
    structures : mapping loop -> structure
        The controller structure of each loop (:mod:`qftlab.controllers`).
    method : {"non-sequential", "sequential"}
        Every loop on its equivalent plant ``q_ii``; or (2 × 2) the first loop of ``order``
        on its own plant (``first_plant``), then the second on the plant the first leaves it.
    order : sequence of int
        The loops in the order of design (the sequential method closes them in this order).
    first_plant : {"element", "equivalent"}
        Sequential method: the first loop is designed on ``p_ii`` (the other loop open) or on
        ``q_ii`` (the other loop closed with a perfect controller).
    steps : mapping, optional
        A step-response spec that each loop's design must meet with its prefilter:
        ``{"tu", "tl", "t", "overshoot", "settling_time"}`` and optionally ``"band"`` and
        ``"prefilter_omega"`` (:func:`qftlab.step_choice.choose_by_steps`). The loop's design is
        then the least-gain one among the optimiser's alternatives (eq. 9's PID: the real-
        and the complex-zero optimum) whose steps meet it; the sequential method closes the
        first loop with that one.
    refine : int
        Refinement passes after the method's (2 × 2 only, at most :data:`MAX_REFINE`): each
        pass designs every loop again,
        in ``order``, on the plant the other loop's latest controller leaves it
        (:func:`sequential_plant`), so that the loop designed last meets its specs on the
        coupled loop exactly and the other one against the other loop's previous
        controller. The non-sequential method's equivalent plants assume the other loop's
        gain infinite; a pass replaces that by the real controller.
    **optimiser
        Passed to :func:`qftlab.design.optimal_controller` (``margin_db``,
        ``min_gain_reduction_db``, ``seed``, ...).

    Returns
    -------
    dict
        loop -> ``{"design": Design, "plant": ParametricPlant, "templates": TemplateSet,
        "bounds": dict}``: the design and the family, templates and bounds it was verified
        on; with ``steps`` also ``"optimum"`` (the optimiser's result) and ``"choice"`` (the
        :class:`~qftlab.step_choice.StepChoice`, with the prefilter and the steps), and
        ``"history"``: the controller of every pass, first to last.
    """
    _rational(P, "P")
    V.choice(method, "method", ("non-sequential", "sequential"))
    V.choice(first_plant, "first_plant", ("element", "equivalent"))
    try:
        flat = not isinstance(order, (str, bytes)) and np.ndim(order) == 1
    except ValueError:  # ragged
        flat = False
    if not flat:
        raise TypeError(f"order must be a sequence of loop indices, e.g. (0, 1), got "
                        f"{type(order).__name__}")
    loops = [check_index(k, f"order[{n}]", P.n, "a loop index") for n, k in enumerate(order)]
    if sorted(loops) != list(range(P.n)):
        raise ValueError(f"order must list every loop 0..{P.n - 1} once, got {list(order)}")
    if method == "sequential" and P.n != 2:
        raise ValueError("method='sequential' is built for 2 x 2 plants")
    refine = V.integer(refine, "refine", minimum=0)
    if refine > MAX_REFINE:
        raise ValueError(f"refine must be at most {MAX_REFINE} (each pass designs every loop "
                         f"again), got {refine}")
    if refine and P.n != 2:
        raise ValueError("refine passes are built for 2 x 2 plants (refine=0 otherwise)")
    _specs_of(spec_sets, loops, "spec_sets")
    _specs_of(structures, loops, "structures")
    if steps is not None:
        steps = dict(V.mapping(steps, "steps", "a dict of the step spec"))
        need = {"tu", "tl", "t", "overshoot", "settling_time"}
        extra = set(steps) - need - {"band", "prefilter_omega"}
        if not need <= set(steps) or extra:
            raise ValueError(f"steps must give {sorted(need)} (and optionally band, "
                             f"prefilter_omega); missing {sorted(need - set(steps))}, "
                             f"unknown {sorted(extra)}")
    out = {}

    def design_on(k, plant):
        smp = loop_family(plant, P)
        tpl = make_templates(plant, omega, smp)
        bset = compute_all(tpl, list(spec_sets[k]))
        d: Design = optimal_controller(tpl, bset, plant, structures[k], **optimiser)
        # the templates and bounds the design was verified on (a band spec may have added
        # design frequencies)
        r = {"design": d, "plant": plant, "templates": d.templates, "bounds": d.bounds,
             "history": out[k]["history"] if k in out else []}
        if steps is not None:
            candidates = list(d.info.get("alternative_designs", {}).values()) or [d]
            spec = {key: v for key, v in steps.items() if key not in ("tu", "tl", "t")}
            choice = choose_by_steps(candidates, steps["tu"], steps["tl"], steps["t"], **spec)
            r.update(design=choice.design, optimum=d, choice=choice,
                     templates=choice.design.templates, bounds=choice.design.bounds)
        r["history"] = [*r["history"], r["design"].controller]
        out[k] = r

    for step, k in enumerate(loops):
        if method == "non-sequential":
            plant = equivalent_plant(P, k)
        elif step == 0:
            plant = (equivalent_plant(P, k) if first_plant == "equivalent"
                     else _element_plant(P, k))
        else:
            first = loops[0]
            plant = sequential_plant(P, first, out[first]["design"].controller)
        design_on(k, plant)
    for _ in range(refine):
        for k in loops:
            other = 1 - k
            design_on(k, sequential_plant(P, other, out[other]["design"].controller))
    return out


def _element_plant(P: PlantMatrix, i: int) -> ParametricPlant:
    """Element ``p_ii`` over the matrix samples (the loop's plant with the others open)."""
    num, den = _rational(P, "P")
    return _family(num[:, i, i], den[:, i, i], P, f"p{i + 1}{i + 1}")


"""The choice among verified designs by the step responses of their family.

A loop that meets its tracking bounds keeps the family's spread of ``|T|`` within
``|Tu|/|Tl|`` in frequency; that the prefiltered steps then meet an overshoot and a settling
time is the premise of QFT's tracking models, not a consequence of the bounds.
:func:`choose_by_steps` checks it: the candidates (designs of
:func:`qftlab.design.optimal_controller`), from the least high-frequency gain up, each get
their prefilter (:func:`qftlab.prefilter.design_prefilter`) and the step envelopes of their
members (:func:`qftlab.analysis.step_envelopes`); the first whose family meets the spec is
returned, with the table of every candidate tried (:class:`StepChoice`).

Times are in s; overshoot and settling band are fractions of the step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import _validate as V
from .analysis import step_envelopes, step_summary
from .design import Design, InfeasibleDesignError
from .prefilter import PrefilterDesign, design_prefilter

__all__ = ["StepChoice", "choose_by_steps"]


@dataclass(frozen=True)
class StepChoice:
    """Result of :func:`choose_by_steps`.

    Attributes
    ----------
    design : qftlab.design.Design
        The first candidate (smallest high-frequency gain) whose family steps meet the
        time-domain spec.
    prefilter : qftlab.prefilter.PrefilterDesign
        Its prefilter.
    steps : pandas.DataFrame
        Its step envelopes (:func:`qftlab.analysis.step_envelopes`).
    table : pandas.DataFrame
        One row per candidate tried: ``high_frequency_gain``, ``overshoot``,
        ``worst_after_settling``, ``met`` and ``reason`` (why it was not taken).
    index : int
        Position of :attr:`design` among the candidates (sorted by gain).
    """

    design: Design
    prefilter: PrefilterDesign
    steps: pd.DataFrame = field(repr=False)
    table: pd.DataFrame = field(repr=False)
    index: int


def choose_by_steps(candidates, tu, tl, t, *, overshoot: float, settling_time: float,
                    band: float = 0.02, prefilter_omega=None) -> StepChoice:
    """The design of least high-frequency gain whose family meets a step-response spec.

    A loop that meets its tracking bounds keeps the family's spread of ``|T|`` within
    ``|Tu|/|Tl|`` in frequency; that the prefiltered steps then meet an overshoot and a
    settling time is the premise of QFT's tracking models, not a consequence of the
    bounds (phase is free inside the band). This function checks it: each candidate, from
    the smallest gain up, gets its prefilter (:func:`~qftlab.prefilter.design_prefilter`)
    and the step of
    ``F L_k/(1 + L_k)`` of every member of its templates; the first that meets the spec
    is returned.

    Parameters
    ----------
    candidates : sequence of Design
        Verified designs (each carrying its templates, e.g. the real- and complex-zero
        optima in ``Design.info["alternative_designs"]`` of eq. 9's PID), ranked by
        ``high_frequency_gain`` (by ``gain_at_omega_hf`` when their relative degrees
        differ).
    tu, tl : control.TransferFunction
        Tracking models.
    t : array_like
        Uniform time grid from 0 (s) of the steps.
    overshoot : float
        Largest overshoot allowed (fraction of the step).
    settling_time : float
        From then on (s) every step must stay within ``band`` of 1.
    band : float
        Settling band (fraction).
    prefilter_omega : array_like, optional
        Frequencies (rad/s) of the prefilter's band (see
        :func:`~qftlab.prefilter.design_prefilter`).

    Returns
    -------
    StepChoice

    Raises
    ------
    InfeasibleDesignError
        No candidate meets the spec: the message gives each one's worst overshoot and
        deviation after the settling time (or its prefilter's error).
    """
    if isinstance(candidates, Design) or not isinstance(candidates, (list, tuple)) \
            or not candidates:
        raise TypeError("candidates must be a non-empty list of Design (from "
                        "optimal_controller)")
    for k, d in enumerate(candidates):
        V.instance(d, Design, f"candidates[{k}]", "a Design from optimal_controller")
        if d.templates is None:
            raise ValueError(f"candidates[{k}] carries no templates (a Design from "
                             "optimal_controller does)")
    overshoot = V.real(overshoot, "overshoot", nonnegative=True)
    settling_time = V.real(settling_time, "settling_time", positive=True, unit="(s)")
    band = V.real(band, "band", positive=True)
    if len({d.relative_degree for d in candidates}) == 1:
        key = [d.high_frequency_gain for d in candidates]
    elif len({d.omega_hf for d in candidates}) == 1:
        key = [d.gain_at_omega_hf for d in candidates]  # unlike degrees: |G| at omega_hf
    else:
        raise ValueError("candidates of different relative degree must share omega_hf (their "
                         "|G(j omega_hf)| ranks them); pass omega_hf to optimal_controller")
    order = sorted(range(len(candidates)), key=lambda k: key[k])
    rows = []
    for rank, k in enumerate(order):
        d = candidates[k]
        row = {"candidate": k, "structure": getattr(d.structure, "label", str(d.structure)),
            "high_frequency_gain": d.high_frequency_gain, "overshoot": np.nan,
            "worst_after_settling": np.nan, "met": False, "reason": ""}
        try:
            f = design_prefilter(d.templates, d, tu, tl, prefilter_omega)
        except InfeasibleDesignError as exc:
            rows.append({**row, "reason": f"prefilter: {exc}"})
            continue
        env = step_envelopes(d.templates, d.controller, f.prefilter, tu, tl, t)
        summ = step_summary(env, settling_time, band)
        met = summ["overshoot"] <= overshoot and summ["worst_after_settling"] <= band
        reason = "" if met else "; ".join(
            [f"overshoot {summ['overshoot']:.4g} > {overshoot:g}"] * (summ["overshoot"]
                                                                     > overshoot)
            + [f"|y - 1| {summ['worst_after_settling']:.4g} > {band:g} after "
               f"{settling_time:g} s"] * (summ["worst_after_settling"] > band))
        rows.append({**row, "overshoot": summ["overshoot"],
                     "worst_after_settling": summ["worst_after_settling"], "met": met,
                     "reason": reason})
        if met:
            return StepChoice(design=d, prefilter=f, steps=env, table=pd.DataFrame(rows),
                              index=rank)
    raise InfeasibleDesignError(
        "no candidate meets the step spec: " + "; ".join(
            f"gain {r['high_frequency_gain']:.4g}: {r['reason']}" for r in rows))

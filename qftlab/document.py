"""The design document ``data/design.json``: a design's controllers and prefilters, per loop.

:func:`loop_record` writes one loop's entry — the PID's gains (and its derivative filter),
its eq. 11 form when its zeros are real, the prefilter (two real poles, or any prefilter of
unit DC gain as num/den), the high-frequency gain and the margins per design frequency —
:func:`design_document` the document (``{"family", "loops": {"1": ..., "2": ...}, ...}``),
and :func:`read_design` reads the controllers and prefilters back as objects of
:mod:`qftlab.controllers`. The records are JSON-ready: an infinite value is written as
``null``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from . import _validate as V
from .controllers import PID, FilteredPID, LagLead, Prefilter, Rational

__all__ = ["design_document", "loop_record", "read_design"]


def _json_margin(v: float):
    return None if not np.isfinite(v) else round(float(v), 6)


def _prefilter_record(prefilter) -> dict:
    if isinstance(prefilter, Prefilter):
        return {"prefilter_poles": [prefilter.p1,
                                    None if math.isinf(prefilter.p2) else prefilter.p2]}
    V.instance(prefilter, Rational, "prefilter", "a Prefilter or a Rational (unit DC gain)")
    if not np.isclose(prefilter.dc_gain, 1.0, rtol=1e-9):
        raise ValueError(f"prefilter must have unit gain at DC (F(0) = 1), got "
                         f"{prefilter.dc_gain:.6g}")
    return {"prefilter": {"num": prefilter.num.tolist(), "den": prefilter.den.tolist()}}


def loop_record(controller, prefilter, margins: pd.DataFrame) -> dict:
    """One loop's entry of ``data/design.json`` (see :func:`design_document`).

    Parameters
    ----------
    controller : PID, FilteredPID or LagLead
        The loop's controller (a LagLead must be the PID limit, ``a = inf``).
    prefilter : Prefilter or Rational
        Two real poles (``prefilter_poles``) or any prefilter of unit DC gain (written as
        ``"prefilter": {"num": [...], "den": [...]}``, highest power first).
    margins : pandas.DataFrame
        ``omega`` and ``margin_db`` (to the combined bound) per design frequency, e.g.
        :attr:`qftlab.design.Design.margins`; ``inf`` (nothing forbidden at the loop's
        phase) is written as ``null``.

    Returns
    -------
    dict
        ``kp, ki, kd`` (and ``tau`` for a filtered PID), ``K, T1, T2`` of eq. 11 when the
        zeros are real (``null`` otherwise), the prefilter, ``high_frequency_gain`` and
        ``margins_db`` per design frequency (JSON-ready: ``None`` for an infinite value).
    """
    V.instance(controller, (PID, LagLead, FilteredPID), "controller",
               "a PID, FilteredPID or LagLead")
    V.instance(margins, pd.DataFrame, "margins", "a DataFrame with omega and margin_db")
    if not {"omega", "margin_db"} <= set(margins.columns):
        raise ValueError(f"margins needs the columns omega and margin_db, has "
                         f"{list(margins.columns)}")
    if isinstance(controller, LagLead):
        if not controller.is_pid:
            raise ValueError("design.json holds PID controllers; give the a = inf limit")
        controller = controller.pid_limit()
    rec = {"kp": controller.kp, "ki": controller.ki, "kd": controller.kd}
    if isinstance(controller, FilteredPID):
        rec["tau"] = controller.tau
        rec.update(K=None, T1=None, T2=None, high_frequency_gain=controller.high_frequency_gain)
    else:
        try:
            ll = controller.as_lag_lead()
            rec.update(K=ll.K, T1=ll.T1, T2=None if math.isinf(ll.T2) else ll.T2)
        except ValueError:  # complex zeros: eq. 11 cannot write this PID
            rec.update(K=None, T1=None, T2=None)
        rec["high_frequency_gain"] = controller.kd
    rec.update(_prefilter_record(prefilter))
    rec["margins_db"] = {f"{w:g}": _json_margin(m)
                         for w, m in zip(margins["omega"], margins["margin_db"], strict=True)}
    return rec


def design_document(loops: Mapping, family: str = "paper", **extra) -> dict:
    """The ``data/design.json`` document: ``{"family", "loops": {"1": ..., "2": ...}, ...}``.

    Parameters
    ----------
    loops : mapping loop -> dict
        One :func:`loop_record` per loop; the keys (e.g. ``1`` and ``2``) are written as
        strings.
    family : str
        Which family the design was made on (e.g. ``"paper"``).
    **extra
        Stored alongside (e.g. design and tracking frequencies, the specs, notes).
    """
    V.mapping(loops, "loops", "a mapping loop -> loop_record(...)")
    V.string(family, "family")
    return {"family": family, "loops": {str(j): rec for j, rec in loops.items()}, **extra}


def read_design(doc: dict) -> dict:
    """Controllers and prefilters back from a ``data/design.json`` document.

    Parameters
    ----------
    doc : dict
        A :func:`design_document` (e.g. ``qftlab.io.read_json("design.json")``).

    Returns
    -------
    dict
        Loop -> ``(controller, prefilter)``: a :class:`~qftlab.controllers.PID` (or
        :class:`~qftlab.controllers.FilteredPID` when the record has ``tau``) and a
        :class:`~qftlab.controllers.Prefilter` (``prefilter_poles``) or a
        :class:`~qftlab.controllers.Rational` (``prefilter`` num/den). A loop named by an
        integer (``"1"``) gets an ``int`` key.
    """
    if not isinstance(doc, dict) or "loops" not in doc:
        keys = f"; it has {sorted(doc)}" if isinstance(doc, dict) else ""
        raise ValueError(f"doc must be a design.json document with a 'loops' entry (as "
                         f"design_document writes){keys}")
    out = {}
    V.mapping(doc["loops"], "doc['loops']")
    for j, rec in doc["loops"].items():
        key = int(j) if isinstance(j, str) and j.isdigit() else j
        try:
            if rec.get("tau") is not None:
                ctrl = FilteredPID(rec["kp"], rec["ki"], rec["kd"], rec["tau"])
            else:
                ctrl = PID(rec["kp"], rec["ki"], rec["kd"])
            if "prefilter" in rec:
                pre = Rational.from_coefficients(rec["prefilter"]["num"],
                                                 rec["prefilter"]["den"])
            else:
                p1, p2 = rec["prefilter_poles"]
                pre = Prefilter(p1, math.inf if p2 is None else p2)
            out[key] = (ctrl, pre)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"doc['loops'][{j!r}] is not a loop record (kp, ki, kd, and "
                             f"prefilter_poles or prefilter num/den): {exc!r}") from None
    return out

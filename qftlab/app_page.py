"""The loop shaper page the app serves: its problems, read from ``design.json``, and its shaper.

:func:`build_shaper` is what the one code cell of the app's notebook calls (in the page's
kernel); :func:`paper_problems` builds the joints' problems in one place, from the problem
``design.json`` records (design and tracking frequencies, the |T| limit, the loops' plants —
elements of the paper's family or the equivalent plants of its 2 × 2 family — the
disturbance limits and a load spec), with notebook 05's problem as the default for every key
it does not record. "Start from optimum" loads the controllers of ``design.json`` exactly
(their zeros real or complex); when that file is missing the optimum is recomputed
(``design.optimal_pid``, some seconds per joint).

This module is apart from :mod:`qftlab.app` (the server) so that the server process does not
import the QFT engine and python-control (about 2 s on a 2-core machine) before it binds its
port: only the page's kernel needs them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import control
import numpy as np

from . import _validate as V
from . import app, design, document, mimo, paper, specs
from . import io as qio
from .arm import problem as arm_problem
from .controllers import PID
from .interactive import ShaperProblem, loop_shaper
from .plant import ParametricPlant
from .templates import templates

__all__ = ["CROSSOVER", "EQUIVALENT_PLANTS", "PROBLEM_KEYS", "TRACKING_FROM", "build_shaper",
           "paper_problems"]

#: design frequencies the workbook adds to the paper's seven (crossover region, rad/s)
CROSSOVER = (200.0, 500.0)
#: tracking bounds apply from this design frequency on (rad/s), as in notebook 05
TRACKING_FROM = 10.0


#: the keys of ``design.json`` that describe the problem (read by :func:`paper_problems`)
PROBLEM_KEYS = ("design_frequencies", "tracking_frequencies", "stability_margin",
                "workbook_specs", "plants", "family", "family_sampling",
                "prefilter_omega_range")
#: keys of ``design.json`` that describe the saved design, not the problem
_DESIGN_KEYS = ("loops", "relaxed")
#: the equivalent plants of the paper's 2 × 2 family, by the name design.json gives them
EQUIVALENT_PLANTS = {"q11": 0, "q22": 1}


def _loop_frequencies(doc: dict, j: int, omega: np.ndarray) -> np.ndarray:
    """The design frequencies of loop ``j``: the problem's and those its saved margins were
    measured at (a band spec may have added some to the design)."""
    rec = (doc.get("loops") or {}).get(str(j)) or {}
    extra = [float(w) for w in (rec.get("margins_db") or {})]
    return np.union1d(omega, extra) if extra else omega


def _element_problems(published, rec: dict, mu0: float, k0: float, prefilter_omega):
    """Today's problem: loop j on the element P_jj of the paper's family (a 41 × 41 grid),
    robust stability, tracking from 10 rad/s on and the Table 1 disturbance limits."""
    tu, tl = specs.tracking_models(published.overshoot, published.settling_time)
    omega = np.asarray(rec.get("design_frequencies",
                               np.union1d(published.design_frequencies, CROSSOVER)), float)
    tracking_omega = np.asarray(rec.get("tracking_frequencies", omega[omega >= TRACKING_FROM]),
                                float)

    def spec_set(j, stability_margin, disturbance_scale):
        limit = specs.Limit.table(published.design_frequencies,
                                  published.disturbance_bounds[j] * disturbance_scale)
        return [specs.RobustStability(stability_margin),
                specs.Tracking.from_models(tu, tl, omega=tracking_omega),
                specs.Sensitivity(limit, name="disturbance")]

    problems = {}
    for j, name in {int(k): v for k, v in rec["plants"].items()}.items():
        element = published.elements[name]
        plant = ParametricPlant.from_element(element, nominal=element.nominal)
        tpl = templates(plant, _loop_frequencies(rec, j, omega), plant.grid(41))
        problems[j] = ShaperProblem(
            f"joint {j}", tpl, lambda mu, k, j=j: spec_set(j, mu, k), tracking=(tu, tl),
            prefilter_omega=prefilter_omega, paper=published.controllers.get(j),
            stability_margin=mu0, disturbance_scale=k0, defer_bounds=True)
    return problems, {"tracking_frequencies": tracking_omega.tolist(),
                      "design_frequencies": omega.tolist()}


def _equivalent_problems(published, rec: dict, mu0: float, k0: float, prefilter_omega):
    """The MIMO problem of :mod:`qftlab.arm.problem`: loop j on the equivalent plant q_jj of
    the paper's 2 × 2 family (every matrix sample), its specs ``spec_set(j - 1, ...)``."""
    sampling = (rec.get("family_sampling") or {}).get("sampling") or {}
    pb = arm_problem.arm_problem(published, n_random=int(sampling.get("n_random", 1000)),
                                 seed=int(sampling.get("seed", 0)))
    if "design_frequencies" in rec and not np.allclose(
            np.sort(np.asarray(rec["design_frequencies"], float)), pb.omega):
        raise ValueError(f"design.json's design_frequencies {rec['design_frequencies']} are "
                         f"not those of the problem of qftlab.arm.problem ({pb.omega.tolist()})"
                         "; re-run notebook 05")
    problems = {}
    for j, name in {int(k): v for k, v in rec["plants"].items()}.items():
        i = EQUIVALENT_PLANTS[name]
        plant = mimo.equivalent_plant(pb.P, i)
        tpl = templates(plant, _loop_frequencies(rec, j, pb.omega), mimo.loop_family(plant, pb.P))
        problems[j] = ShaperProblem(
            f"joint {j}", tpl, lambda mu, k, i=i: pb.spec_set(i, mu, k), tracking=(pb.tu, pb.tl),
            prefilter_omega=prefilter_omega, paper=published.controllers.get(j),
            stability_margin=mu0, disturbance_scale=k0, defer_bounds=True)
    return problems, {"design_frequencies": pb.omega.tolist()}


def paper_problems(data_dir=None) -> tuple[dict, dict, dict]:
    """The loops of notebook 05 as :class:`~qftlab.interactive.ShaperProblem`: the one place
    that builds the app's problems.

    The problem is the one ``design.json`` records (each key optional):

    ``plants``
        ``{"1": "P11", "2": "P22"}`` (the default, today's problem): loop ``j`` on the
        element ``P_jj`` of the paper's family, a 41 × 41 grid of its box, with robust
        stability, tracking at ``tracking_frequencies`` (default from 10 rad/s on) and the
        Table 1 disturbance limits. ``{"1": "q11", "2": "q22"}``: the MIMO problem of
        :func:`qftlab.arm.problem.arm_problem` (``family_sampling.sampling``'s ``n_random`` and
        ``seed``), loop ``j`` on the equivalent plant ``q_jj`` of the 2 × 2 family, every
        matrix sample, with its ``spec_set`` (robust stability, tracking over the band,
        Table 1, the cross-coupling bound, the load spec).
    ``design_frequencies``
        rad/s (default the paper's seven and 200, 500 rad/s); a loop's saved
        ``margins_db`` may add the frequencies its design was verified at.
    ``stability_margin``
        the workbook's ``|T|`` limit (default the paper's 1.2); for a relaxed document
        (``"relaxed": true``) the limit it was checked against, the workbook's being
        ``workbook_specs``.
    ``prefilter_omega_range``
        ``[lo, hi]`` (rad/s) of the prefilter fit (default 10 rad/s to the bandwidth of the
        upper tracking model).

    Every other key of ``design.json`` is kept as it is in what "save" writes.

    Parameters
    ----------
    data_dir : str or pathlib.Path, optional
        Folder with ``paper.json`` (falls back to the repository's copy when absent there) and
        ``design.json`` (the problem and the optimum; recomputed when absent). Default:
        ``QFTLAB_DATA_DIR`` or the repository's ``data/``.

    Returns
    -------
    problems : dict
        ``{1: ShaperProblem, 2: ShaperProblem}``, each with the published PID and the optimum
        (a PID, its zeros real or complex); their bounds are computed when first needed.
    extra_document : dict
        The entries ``save`` writes beside the loops: the problem's keys and every other key
        of ``design.json``.
    info : dict
        ``data_dir``, ``paper_json`` (path read), ``optimum_source`` (``"design.json"`` or
        ``"recomputed"``), ``plants`` (loop -> plant name), ``not_loaded`` (loop -> why its
        saved controller is not the start), ``design_json_signature`` (its size and
        modification time, or None).
    """
    folder = app.data_folder(data_dir)
    paper_json = folder / "paper.json"
    if not paper_json.is_file():
        paper_json = qio.REPO_ROOT / "data" / "paper.json"
    published = paper.load(paper_json)
    design_json = folder / "design.json"
    signature = _signature(design_json)
    doc = json.loads(design_json.read_text(encoding="utf-8")) if signature else None
    rec = dict(doc or {})
    V.mapping(rec, "design.json", "a JSON object")
    rec["plants"] = dict(V.mapping(rec.get("plants", {"1": "P11", "2": "P22"}),
                                   "design.json's plants", 'e.g. {"1": "P11", "2": "P22"}'))
    relaxed = bool(rec.get("relaxed", False))
    workbook = rec.get("workbook_specs") if relaxed else rec
    workbook = workbook if isinstance(workbook, Mapping) else {}
    mu0 = float(workbook.get("stability_margin", published.stability_margin))
    k0 = float(workbook.get("disturbance_scale", 1.0))
    tu, _ = specs.tracking_models(published.overshoot, published.settling_time)
    lo, hi = rec.get("prefilter_omega_range", (10.0, float(control.bandwidth(tu))))
    decades = math.log10(float(hi) / float(lo))
    prefilter_omega = np.logspace(math.log10(float(lo)), math.log10(float(hi)),
                                  max(200, int(math.ceil(50 * decades)) + 1))
    names = set(rec["plants"].values())
    if names <= set(published.elements):
        problems, keys = _element_problems(published, rec, mu0, k0, prefilter_omega)
    elif names <= set(EQUIVALENT_PLANTS):
        problems, keys = _equivalent_problems(published, rec, mu0, k0, prefilter_omega)
    else:
        raise ValueError(f"design.json's plants {rec['plants']} must all be elements of "
                         f"paper.json ({', '.join(sorted(published.elements))}) or all "
                         f"equivalent plants ({', '.join(EQUIVALENT_PLANTS)})")

    not_loaded = {}
    if doc is not None and "loops" in doc:
        source = "design.json"
        saved = document.read_design(doc)
        for j, p in problems.items():
            ctrl = saved[j][0] if j in saved else None
            if type(ctrl) is PID and ctrl.kd > 0 and ctrl.ki > 0:
                p.optimum = ctrl  # exactly, its zeros real or complex
            else:
                p.optimum = None
                not_loaded[j] = ("no loop" if ctrl is None else
                                 f"a {type(ctrl).__name__}, not the ideal PID the shaper shapes")
    else:
        source = "recomputed"
        for p in problems.values():
            p.recompute_bounds(mu0, k0)
            p.optimum = design.optimal_pid(p.templates, p.bounds, zeros="any", seed=0,
                                           maxiter=20, popsize=8,
                                           dense_omega=np.logspace(-2, 4, 300)).pid
    extra = {k: v for k, v in rec.items() if k not in _DESIGN_KEYS}
    if relaxed:
        for k in ("stability_margin", "disturbance_scale", "workbook_specs"):
            extra.pop(k, None)
    extra.update(keys)
    extra.update({
        "stability_margin": mu0,
        "prefilter_omega_range": [float(prefilter_omega[0]), float(prefilter_omega[-1])],
    })
    if k0 != 1.0:
        extra["disturbance_scale"] = k0
    info = {"data_dir": folder, "paper_json": paper_json, "optimum_source": source,
            "plants": {int(k): v for k, v in rec["plants"].items()}, "not_loaded": not_loaded,
            "design_json_signature": signature}
    return problems, extra, info


def _signature(path: Path):
    """``(size, mtime_ns)`` of a file, or None when it is missing."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return (st.st_size, st.st_mtime_ns)


def _info_html(info: dict) -> str:
    plants = ", ".join(f"joint {j} on {name}" for j, name in info["plants"].items())
    lines = [f"data folder: {info['data_dir']} (optimum from {info['optimum_source']}; "
             f"{plants})"]
    for j, why in info["not_loaded"].items():
        lines.append(f"joint {j}: design.json holds {why}; it starts from the published PID")
    return "<br>".join(f"<span style='color:#57606a'>{x}</span>" for x in lines)


def build_shaper(data_dir=None):
    """The loop shaper of the app page, saving into the data folder.

    A page served from a preheated kernel was built before the page was opened: when its chart
    connects, ``design.json`` is looked at again and, if it changed since (a save from
    another page, a re-run of notebook 05), the page is rebuilt from it.

    Parameters
    ----------
    data_dir : str or pathlib.Path, optional
        See :func:`paper_problems`; "save" writes ``design.json`` there.

    Returns
    -------
    qftlab.interactive.LoopShaper
        Every joint, each starting on its optimum.
    """
    problems, extra, info = paper_problems(data_dir)
    shaper = loop_shaper(problems, save_path=info["data_dir"] / "design.json",
                         extra_document=extra)
    shaper.info.value = _info_html(info)
    built = {"signature": info["design_json_signature"]}

    def on_chart_message(_widget, content, _buffers):
        if not isinstance(content, dict) or content.get("type") != "initialized":
            return
        now = _signature(info["data_dir"] / "design.json")
        if now == built["signature"]:
            return
        built["signature"] = now
        fresh = build_shaper(info["data_dir"])
        # the displayed box takes the fresh shaper's widgets (this shaper's are then unused)
        shaper.ui.children = fresh.ui.children

    shaper.canvas.on_msg(on_chart_message)
    return shaper



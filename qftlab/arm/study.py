"""The design study of the paper's case: how the MIMO method, the PID form and the
specifications move the high-frequency gain ``kd`` of each loop.

Each variant designs both loops of :func:`qftlab.arm.problem.arm_problem` with
:func:`qftlab.mimo.design_loops` and the optimiser of :mod:`qftlab.design` (every design
verified before it is returned), takes for each loop the least-``kd`` design whose family
steps meet the paper's step spec with its prefilter (:meth:`ArmProblem.step_spec`), and
records per loop the PID, ``kd``, the optimiser's best ``kd``, the binding specs, the steps
and the time:

* ``refined`` — the design of notebook 05: ``non-sequential``, then one refinement pass
  (:func:`qftlab.mimo.design_loops` ``refine=1``): each loop designed again on the plant the
  other loop's controller leaves it, so that the specs hold on the coupled 2 × 2 loop;
* ``non-sequential`` — each loop on its equivalent plant ``q_ii`` with every spec, the PID of
  eq. 9 (zeros real or complex), stable down to half its gain;
* ``sequential`` — loop 1 on ``p11``, then loop 2 on the plant loop 1 leaves it;
* ``eq. 11`` — the PID with two real zeros only;
* ``conditionally stable allowed`` — without the half-gain stability requirement;
* ``no tracking`` — the frequency-domain specs without tracking: the floor that they set
  (no prefilter meets the step spec then, so the steps are not asked for);
* ``Tu zero ×k``, ``Tl pole ×k`` — other tracking models (the factors of
  :func:`qftlab.specs.tracking_models`), to show how much of ``kd`` the workbook's own
  choice of models costs.

It takes minutes, so notebook 05 reads the committed ``data/design_study.csv`` unless asked
to re-run (``QFTLAB_DESIGN_STUDY=1``, or ``python -m qftlab.arm.study --full``, which writes
the file and its ``data/design_study_meta.json``), and :func:`workbook_design` rebuilds the
``refined`` design from the file's gains and verifies it again on its plants.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np
import pandas as pd

from .. import __version__, specs
from .. import io as qio
from ..bounds import compute_all
from ..controllers import PID
from ..design import MARGIN_DB, PIDDesign
from ..mimo import design_loops, equivalent_plant, loop_family, sequential_plant
from ..step_choice import choose_by_steps
from ..structures import PIDStructure
from ..templates import templates as make_templates
from ..verify import verify_design
from .problem import ArmProblem, arm_problem

__all__ = ["DESIGN_RANDOM", "GAIN_REDUCTION_DB", "STUDY_FILE", "VARIANTS", "WORKBOOK_VARIANT",
           "binding_specs", "design_study", "main", "read_or_run", "workbook_design"]

#: The half-gain stability requirement (dB): the loops stay stable for every gain down to
#: half the design's, as the gain study of notebook 07 (gains × 0.5) asks.
GAIN_REDUCTION_DB = 20.0 * math.log10(2.0)
#: Random matrix samples of the design family (besides the 256 box corners): notebook 05
#: designs on these, notebook 06 checks on 1000.
DESIGN_RANDOM = 200
#: The committed result file in ``data/``.
STUDY_FILE = "design_study.csv"
#: The variants, in the order of the table.
VARIANTS = ("refined", "non-sequential", "sequential", "eq. 11",
            "conditionally stable allowed", "no tracking", "Tu zero x3", "Tu zero x8",
            "Tl pole x3", "Tl pole x8")
#: The variant that is the workbook's design (notebook 05, ``data/design.json``).
WORKBOOK_VARIANT = "refined"
#: Columns written with 10 significant digits (the gains a design is rebuilt from; the rest
#: of the table has 6).
_GAIN_COLUMNS = ("kp", "ki", "kd", "optimum_kp", "optimum_ki", "optimum_kd")


def binding_specs(design, tol_db: float = 0.05) -> str:
    """The specs and design frequencies at which a design sits at its margin.

    Parameters
    ----------
    design : qftlab.design.Design
    tol_db : float
        Within this of the design's margin counts as binding (dB).

    Returns
    -------
    str
        ``"tracking@10, coupling@10000"`` etc.; ``"stability (dense)"`` when the dense
        robust-stability peak is within ``tol_db`` of its limit.
    """
    m = design.margins
    out = []
    for col in [c for c in m.columns if c.startswith("margin_") and c != "margin_db"]:
        near = np.abs(m[col].to_numpy() - design.margin_db) <= tol_db
        out += [f"{col[7:]}@{w:g}" for w in m["omega"].to_numpy()[near]]
    mu = design.info.get("stability_margin")
    peak = design.robust_stability_peak
    if mu and 20 * math.log10(mu / peak) <= design.margin_db + tol_db:
        out.append("stability (dense)")
    return ", ".join(out) or "poles"


def _variant(problem: ArmProblem, name: str, seed: int):
    method, structure, reduction, tracking, models, refine = "non-sequential", "any", \
        GAIN_REDUCTION_DB, True, None, 0
    if name == "refined":
        refine = 1
    elif name == "sequential":
        method = "sequential"
    elif name == "eq. 11":
        structure = "real"
    elif name == "conditionally stable allowed":
        reduction = None
    elif name == "no tracking":
        tracking = False
    elif name.startswith(("Tu zero", "Tl pole")):
        k = float(name.split("x")[-1])
        kw = {"zero_factor": k} if name.startswith("Tu") else {"pole_factor": k}
        models = specs.tracking_models(**kw)
    elif name != "non-sequential":
        raise ValueError(f"unknown variant {name!r}; the variants are {list(VARIANTS)}")
    spec_sets = {i: problem.spec_set(i, tracking=tracking, tracking_models=models)
                 for i in (0, 1)}
    structures = {i: PIDStructure(zeros=structure) for i in (0, 1)}
    return design_loops(problem.P, spec_sets, problem.omega, structures, method=method,
                        min_gain_reduction_db=reduction, seed=seed, refine=refine,
                        steps=problem.step_spec() if tracking else None)


def _zeros(g) -> str:
    return "real" if g.kp**2 >= 4 * g.kd * g.ki else "complex"


def design_study(problem: ArmProblem | None = None, variants=VARIANTS, seed: int = 0
                 ) -> pd.DataFrame:
    """Run the variants (module docstring) and tabulate them.

    Returns
    -------
    pandas.DataFrame
        One row per variant and loop: ``variant, loop`` (1, 2), ``kp, ki, kd``,
        ``zeros`` (real/complex), ``binding``, ``max_T`` of the design taken (the least
        ``kd`` whose family steps meet the paper's 5 % / 0.08 s with its prefilter,
        :func:`qftlab.step_choice.choose_by_steps`), ``optimum_kd``, ``optimum_zeros`` of the
        optimiser's best (frequency-domain specs only), ``step_settling`` (worst ``|y − 1|``
        after 0.08 s) and ``step_overshoot`` of the design taken, ``seconds`` (the
        optimiser's), ``optimum_kp, optimum_ki``, ``design_omega`` (the design frequencies
        the verification added, rad/s, space-separated); a variant that no PID meets has
        ``kd`` NaN and the reason in ``binding``.
    """
    problem = arm_problem(n_random=DESIGN_RANDOM) if problem is None else problem
    rows = []
    for name in variants:
        start = time.perf_counter()
        try:
            result = _variant(problem, name, seed)
        except ValueError as exc:  # InfeasibleDesignError is a ValueError
            rows += [{"variant": name, "loop": j, "kp": np.nan, "ki": np.nan, "kd": np.nan,
                      "zeros": "", "binding": f"infeasible: {exc}"[:300], "max_T": np.nan,
                      "optimum_kd": np.nan, "optimum_zeros": "", "step_settling": np.nan,
                      "step_overshoot": np.nan, "optimum_kp": np.nan, "optimum_ki": np.nan,
                      "design_omega": "", "seconds": time.perf_counter() - start}
                     for j in (1, 2)]
            continue
        for i, r in result.items():
            d = r["design"]
            g = d.controller
            opt = r.get("optimum", d)
            first = (r["choice"].table.iloc[r["choice"].index] if "choice" in r else
                     {"worst_after_settling": np.nan, "overshoot": np.nan})
            rows.append({"variant": name, "loop": i + 1, "kp": g.kp, "ki": g.ki, "kd": g.kd,
                         "zeros": _zeros(g), "binding": binding_specs(d),
                         "max_T": d.robust_stability_peak,
                         "optimum_kd": opt.controller.kd, "optimum_zeros": _zeros(opt.controller),
                         "step_settling": first["worst_after_settling"],
                         "step_overshoot": first["overshoot"],
                         "optimum_kp": opt.controller.kp, "optimum_ki": opt.controller.ki,
                         "design_omega": " ".join(f"{w:.10g}" for w in
                                                  opt.info["added_design_frequencies"]),
                         "seconds": opt.info["seconds"]})
    return pd.DataFrame(rows)


def workbook_design(problem: ArmProblem, table: pd.DataFrame | None = None,
                    variant: str = WORKBOOK_VARIANT) -> dict:
    """A design of the study rebuilt from its gains and verified again on its plants.

    The optimiser's run takes minutes; its result, the gains of each loop, is in
    ``data/design_study.csv``. This rebuilds each loop's plant (for ``refined``: the plant
    the other loop's controller leaves it, :func:`qftlab.mimo.sequential_plant`, which is the
    coupled loop's exactly; otherwise the equivalent plant ``q_ii``), its templates at the
    design frequencies and those the verification added, the bounds of every spec, and
    verifies the PID there (:meth:`qftlab.design.PIDDesign.from_controller`, the 0.1 dB
    margin of the search asked for). The optimiser's best of each loop (when the step spec
    took another) is verified the same way, and :func:`qftlab.step_choice.choose_by_steps` fits
    the prefilters and checks the steps of both.

    Parameters
    ----------
    problem : ArmProblem
        The problem the study ran on (:func:`qftlab.arm.problem.arm_problem` with
        :data:`DESIGN_RANDOM` random samples).
    table : pandas.DataFrame, optional
        The study's table; default :func:`read_or_run`.
    variant : str
        Which row pair; not ``sequential`` (its first loop's plant is ``p11``).

    Returns
    -------
    dict
        loop (0, 1) -> ``{"design", "optimum", "choice", "plant", "templates", "bounds",
        "row", "specs_met"}`` as :func:`qftlab.mimo.design_loops` gives them with ``steps``
        (``design`` and ``optimum`` are verifications of the file's gains with the search's
        0.1 dB margin, not the optimiser's own records; ``row`` is the table's row;
        ``specs_met`` the :class:`~qftlab.verify.Verification` of the specs themselves, no
        margin asked: a loop refined against the other loop's previous controller may keep
        a little less than 0.1 dB on the final one).

    Raises
    ------
    ValueError
        The table has no such variant, or no PID met it.
    """
    if not isinstance(problem, ArmProblem):
        raise TypeError(f"problem must be an ArmProblem (qftlab.arm.problem.arm_problem), got "
                        f"{type(problem).__name__}")
    if variant == "sequential" or variant not in VARIANTS:
        raise ValueError(f"variant must be one of {[v for v in VARIANTS if v != 'sequential']}"
                         f", got {variant!r}")
    table = read_or_run(problem) if table is None else table
    rows = table[table["variant"] == variant].set_index("loop")
    if sorted(rows.index) != [1, 2] or rows[["kp", "ki", "kd"]].isna().any(axis=None):
        raise ValueError(f"the study's table has no design for variant {variant!r}; re-run "
                         "it (QFTLAB_DESIGN_STUDY=1 or python -m qftlab.arm.study --full)")
    gains = {i: PID(*(float(rows.loc[i + 1, c]) for c in ("kp", "ki", "kd"))) for i in (0, 1)}
    steps = problem.step_spec()
    tu, tl, t = steps.pop("tu"), steps.pop("tl"), steps.pop("t")
    out = {}
    for i in (0, 1):
        row = rows.loc[i + 1]
        plant = (sequential_plant(problem.P, 1 - i, gains[1 - i]) if variant == "refined"
                 else equivalent_plant(problem.P, i))
        added = row["design_omega"]
        added = [float(w) for w in added.split()] if isinstance(added, str) else []
        tpl = make_templates(plant, np.union1d(problem.omega, added),
                             loop_family(plant, problem.P))
        bset = compute_all(tpl, problem.spec_set(i))
        info = {"stability_margin": problem.stability_margin,
                "source": f"{STUDY_FILE}, variant {variant!r}"}

        kw = {"margin_db": MARGIN_DB, "stability_margin": problem.stability_margin,
              "info": info}
        d = PIDDesign.from_controller(gains[i], tpl, bset, **kw)
        opt = PID(*(float(row[c]) for c in ("optimum_kp", "optimum_ki", "optimum_kd")))
        optimum = d if opt == gains[i] else PIDDesign.from_controller(opt, tpl, bset, **kw)
        choice = choose_by_steps([optimum, d] if optimum is not d else [d], tu, tl, t, **steps)
        specs_met = verify_design(gains[i], tpl, bset, margin_db=0.0,
                                  stability_margin=problem.stability_margin)
        out[i] = {"design": d, "optimum": optimum, "choice": choice, "plant": plant,
                  "templates": tpl, "bounds": bset, "row": row, "specs_met": specs_met}
    return out


def read_or_run(problem: ArmProblem | None = None) -> pd.DataFrame:
    """``data/design_study.csv``, or a fresh run when ``QFTLAB_DESIGN_STUDY=1`` (written)."""
    if os.environ.get("QFTLAB_DESIGN_STUDY") == "1" or not qio.exists(STUDY_FILE):
        return _write(design_study(problem))
    return qio.read_csv(STUDY_FILE)


def _write(table: pd.DataFrame) -> pd.DataFrame:
    print(f"design study: {len(table)} rows, optimiser {table['seconds'].sum():.1f} s")
    out = table.drop(columns=["seconds"]).assign(**{
        c: table[c].map(lambda v: f"{v:.10g}") for c in _GAIN_COLUMNS})
    qio.write_csv(out, STUDY_FILE, significant=6)
    qio.write_json({"variants": list(table["variant"].unique()), "seed": 0,
                    "version": __version__,
                    "digits": "6 significant; the gains 10 (the optimum's kd is determined to "
                              "about 1e-5 relative by the search's tolerances, the design "
                              "is rebuilt from the gains as written)"},
                   "design_study_meta.json")
    return qio.read_csv(STUDY_FILE)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m qftlab.arm.study",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--full", action="store_true",
                        help="run every variant and write data/design_study.csv")
    args = parser.parse_args(argv)
    if not args.full:
        parser.print_help()
        return 0
    table = _write(design_study())
    print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())

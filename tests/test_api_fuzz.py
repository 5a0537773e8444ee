"""Fuzz of the public API: every wrong argument is answered by an error that names it.

``ENTRIES`` is a table of the public entry points (functions, constructors and methods), each
with a set of valid keyword arguments. For every entry and every argument, the argument alone
is replaced by wrong values — wrong types, NaN/inf, empty, ragged and mis-shaped arrays,
callables returning garbage — first from a fixed pool, then from hypothesis-generated arrays
(derandomized). The call may succeed (some replacements are valid values), but if it fails it
must raise ``TypeError`` or ``ValueError`` whose message names the argument (or one of its
listed aliases), or one of the documented domain errors (``InfeasibleSpecError``,
``SimulationError``, and ``FileNotFoundError`` for readers of missing files).

The mistakes caught: an unchecked argument that surfaces as ``AttributeError``,
``IndexError``, ``KeyError`` or numpy's ``could not convert string to float`` deep inside a
kernel; a check that raises the wrong class; a message that does not say which argument is
wrong. ``test_every_public_name_is_in_the_table`` keeps the table complete: a new public name
in a covered module fails it until an entry (or an exemption with its reason) is added. To
cover a new module, append its entries to ``ENTRIES`` and the module to ``MODULES``. Writers (``io.write_*``, ``plotting.save``) run
with the data and figure folders pointed at a scratch folder. ``pytest -s`` prints the number
of entry points and arguments covered.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import control
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from qftlab import (
    analysis,
    bounds,
    controllers,
    design,
    document,
    interactive,
    io,
    mimo,
    paper,
    plotting,
    prefilter,
    specs,
    step_choice,
    structures,
    verify,
)
from qftlab import design_check as dcheck
from qftlab import templates as tmod
from qftlab.arm import (
    identify,
    laws,
    linearize,
    nonlinear,
    paths,
    records,
    robot,
    simulate,
    validation,
)
from qftlab.plant import (
    ParameterSamples,
    ParametricPlant,
    check_frequencies,
    check_samples,
    integrator_lag,
)

# ---------------------------------------------------------------------- shared valid objects
W = np.array([0.5, 2.0, 10.0])


@functools.cache
def plant():
    return ParametricPlant.rational(lambda k, a: ([k], [1.0, a, 0.0]),
                                    {"k": (1.0, 4.0), "a": (1.0, 5.0)})


@functools.cache
def tpl():
    return tmod.templates(plant(), W, plant().grid(5))


@functools.cache
def stab():
    return bounds.compute_bounds(tpl(), specs.RobustStability(1.2))


@functools.cache
def arm():
    return robot.TwoLinkArm()


@functools.cache
def ellipse():
    return paths.ellipse_path(duration=1.0, dt=0.01)


@functools.cache
def trajectory():
    return paths.joint_motion("m", 1.0, (0.1, 0.2), (0.3, 0.1), (((0.1, 2, 0.0),), ()), dt=0.01)


@functools.cache
def record():
    t = np.linspace(0.0, 2.0, 201)
    u = np.sin(3.0 * t)
    return t, u, identify.simulate_integrator_lag(t, u, 1.0, 2.0)


@functools.cache
def models():
    return specs.tracking_models(0.05, 0.08)


@functools.cache
def axes():
    fig, ax = plt.subplots()
    return ax


def _fresh_ax():
    ax = axes()
    ax.cla()
    return ax


@functools.cache
def _scratch_dir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="qftlab-fuzz-")  # removed at interpreter exit


def _scratch() -> str:
    return _scratch_dir().name


def _in_scratch(func):
    """``func`` with data/ and figures/ pointed at a scratch folder (writers are fuzzed too)."""

    def call(**kw):
        with contextlib.ExitStack() as stack:
            for attr in ("DATA_DIR", "FIGURES_DIR"):
                old = getattr(io, attr)
                setattr(io, attr, io.Path(_scratch()))
                stack.callback(setattr, io, attr, old)
            return func(**kw)

    return call


def _tf():
    return control.tf([1.0], [1.0, 1.0])


def _elem():
    return paper.ElementInterval("P11", (0.6, 1.1), (0.01, 30.0))


# ---------------------------------------------------------------------- the table
@dataclass
class Entry:
    """One public entry point.

    Attributes
    ----------
    target : str
        ``module.Name`` or ``module.Name.method``; ``Name`` is the ``__all__`` export covered.
    call : callable
        ``call(**kwargs)`` runs the entry point.
    good : callable
        Returns valid keyword arguments; each of them is fuzzed in turn.
    aliases : dict
        Argument -> further words accepted in the message (e.g. ``"frequenc"`` for omega).
    allowed : tuple of exception types
        Documented errors beyond TypeError/ValueError (their message need not name the
        argument).
    skip : tuple of str
        Arguments not fuzzed (with the reason in a comment at the entry).
    """

    target: str
    call: Callable
    good: Callable[[], dict]
    aliases: dict = field(default_factory=dict)
    allowed: tuple = ()
    skip: tuple = ()

    @property
    def args(self) -> list[str]:
        return [k for k in self.good() if k not in self.skip]


def _spec_entry(cls):
    return Entry(f"specs.{cls.__name__}", lambda **kw: cls(**kw),
                 lambda: {"limit": 1.2, "omega": [2.0], "name": "x"})


OMEGA = {"omega": ("frequenc",)}
DOMAIN = (bounds.InfeasibleSpecError, simulate.SimulationError)

ENTRIES: list[Entry] = [
    # -- plant
    Entry("plant.check_frequencies", check_frequencies, lambda: {"omega": [1.0, 2.0]}),
    Entry("plant.ParametricPlant",
          lambda **kw: ParametricPlant(**kw).freqresp(W, ParametricPlant(**kw).grid(3)),
          lambda: {"response": lambda s, k: k / (s + 1.0), "parameters": {"k": (1.0, 2.0)},
                   "nominal": {"k": 1.5}, "spacing": "linear", "name": "P"},
          aliases={"parameters": ("parameter",), "spacing": ("spacing",),
                   "nominal": ("nominal",)}),
    Entry("plant.ParametricPlant.rational",
          lambda **kw: ParametricPlant.rational(**kw).freqresp(W),
          lambda: {"builder": lambda k: ([k], [1.0, 1.0]), "parameters": {"k": (1.0, 2.0)},
                   "nominal": {"k": 1.5}, "spacing": "linear", "name": "P"},
          aliases={"parameters": ("parameter", "builder"), "spacing": ("spacing",),
                   "nominal": ("nominal", "parameter")}),
    Entry("plant.ParametricPlant.coefficients", lambda **kw: plant().coefficients(**kw),
          lambda: {"samples": plant().grid(3)}),
    Entry("plant.ParametricPlant.nominal_coefficients",
          lambda: plant().nominal_coefficients(), dict),
    Entry("plant.integrator_lag", integrator_lag, lambda: {"a": 1.0, "b": 2.0}),
    Entry("plant.check_samples", check_samples,
          lambda: {"samples": plant().grid(3), "name": "samples"}),
    Entry("plant.ParametricPlant.from_element", ParametricPlant.from_element,
          lambda: {"element": _elem(), "nominal": {"a": 0.8, "b": 1.0}},
          aliases={"nominal": ("parameter",)}),
    Entry("plant.ParametricPlant.from_transfer_function",
          lambda **kw: ParametricPlant.from_transfer_function(**kw).freqresp(W),
          lambda: {"builder": lambda k: control.tf([k], [1.0, 1.0]),
                   "parameters": {"k": (1.0, 2.0)}, "nominal": {"k": 1.0}},
          aliases={"parameters": ("parameter", "builder"), "nominal": ("parameter",)}),
    Entry("plant.ParametricPlant.grid", lambda **kw: plant().grid(**kw),
          lambda: {"n": 3, "spacing": "log"}, aliases={"n": ("parameter",)}),
    Entry("plant.ParametricPlant.edges", lambda **kw: plant().edges(**kw),
          lambda: {"n": 3, "spacing": "linear"}, aliases={"spacing": ("spacing",)}),
    Entry("plant.ParametricPlant.random", lambda **kw: plant().random(**kw),
          lambda: {"n": 4, "seed": 1, "spacing": "linear"}),
    Entry("plant.ParametricPlant.points", lambda **kw: plant().points(**kw),
          lambda: {"values": {"k": [1.0, 2.0, 3.0], "a": [1.0, 2.0, 3.0]},
                   "boundary": [0, 1, 2]},
          aliases={"values": ("parameter", "points")}),
    Entry("plant.ParametricPlant.axis", lambda **kw: plant().axis(**kw),
          lambda: {"name": "k", "n": 3, "spacing": "log"},
          aliases={"name": ("parameter",), "n": ("parameter",), "spacing": ("parameter",)}),
    Entry("plant.ParametricPlant.freqresp", lambda **kw: plant().freqresp(**kw),
          lambda: {"omega": W, "samples": plant().grid(3), "check_finite": True},
          aliases=OMEGA),
    Entry("plant.ParametricPlant.nominal_response",
          lambda **kw: plant().nominal_response(**kw), lambda: {"omega": W}, aliases=OMEGA),
    Entry("plant.ParametricPlant.with_nominal", lambda **kw: plant().with_nominal(**kw),
          lambda: {"nominal": {"k": 2.0, "a": 2.0}}, aliases={"nominal": ("parameter",)}),
    Entry("plant.ParametricPlant.default_samples",
          lambda **kw: plant().default_samples(**kw),
          lambda: {"omega": W, "tol_db": 1.0, "tol_deg": 2.0, "seed": 0, "max_points": 5000},
          aliases=OMEGA),
    Entry("plant.ParameterSamples", ParameterSamples,
          lambda: {"values": {"k": [1.0, 2.0, 3.0]}, "kind": "points", "boundary": [0, 1, 2]}),
    # -- templates
    Entry("templates.templates", tmod.templates,
          lambda: {"plant": plant(), "omega": W, "samples": plant().grid(3)}, aliases=OMEGA),
    Entry("templates.TemplateSet.from_response", tmod.TemplateSet.from_response,
          lambda: {"omega": [1.0, 2.0], "response": [[1 + 1j, 2 + 0j], [0.5j, 1 + 0j]],
                   "nominal": [1 + 1j, 0.5j], "boundary": None, "name": "P"},
          aliases={"omega": ("frequenc",), "response": ("response", "template"),
                   "nominal": ("nominal",)}),
    Entry("templates.wrap_phase", tmod.wrap_phase, lambda: {"phase_deg": [10.0, -400.0]}),
    Entry("templates.family_members", tmod.family_members,
          lambda: {"family": tpl(), "samples": plant().grid(3), "name": "family"},
          aliases={"samples": ("parameter",)}),
    Entry("templates.TemplateSet.index", lambda **kw: tpl().index(**kw), lambda: {"omega": 2.0},
          aliases=OMEGA),
    Entry("templates.TemplateSet.__getitem__", lambda i: tpl()[i], lambda: {"i": 1},
          aliases={"i": ("index",)}, allowed=(IndexError,)),
    Entry("templates.TemplateSet.outline_indices", lambda **kw: tpl().outline_indices(**kw),
          lambda: {"i": 1}, allowed=(IndexError,)),
    Entry("templates.TemplateSet.boundary_region", lambda **kw: tpl().boundary_region(**kw),
          lambda: {"cells": 8}),
    # -- specs
    Entry("specs.Limit.constant", specs.Limit.constant, lambda: {"value": 1.2}),
    Entry("specs.Limit.table", specs.Limit.table,
          lambda: {"omega": [1.0, 2.0], "values": [0.5, np.nan]},
          aliases={"omega": ("frequenc",), "values": ("limit table",)}),
    Entry("specs.Limit.transfer_function", specs.Limit.transfer_function,
          lambda: {"tf": _tf()}),
    Entry("specs.Limit.function", lambda func: specs.Limit.function(func)(W),
          lambda: {"func": lambda w: 1.0 + w}, aliases={"func": ("limit",)}),
    Entry("specs.Limit.coerce", specs.Limit.coerce, lambda: {"limit": 1.2}),
    Entry("specs.Limit.__call__", lambda omega: specs.Limit.table([1.0, 10.0], [1.0, 2.0])(omega),
          lambda: {"omega": [2.0]}, aliases=OMEGA),
    _spec_entry(specs.RobustStability),
    _spec_entry(specs.Sensitivity),
    _spec_entry(specs.InputDisturbance),
    _spec_entry(specs.ControlEffort),
    _spec_entry(specs.Tracking),
    Entry("specs.Spec.active", lambda omega: specs.RobustStability(1.2, omega=[2.0]).active(omega),
          lambda: {"omega": W}, aliases=OMEGA),
    Entry("specs.Sensitivity.band", lambda **kw: specs.Sensitivity(**kw),
          lambda: {"limit": 0.5, "band": (0.0, 1000.0), "name": "x"}),
    Entry("specs.Tracking.from_models.band", specs.Tracking.from_models,
          lambda: {"upper": models()[0], "lower": models()[1], "band": (1.0, np.inf)},
          aliases={"upper": ("upper",), "lower": ("lower",)}),
    Entry("specs.Spec.applies", lambda omega: specs.Sensitivity(0.5, band=(1.0, 5.0)).applies(omega),
          lambda: {"omega": W}, aliases=OMEGA),
    Entry("specs.Spec.check_active",
          lambda omega: specs.Sensitivity(0.5, band=(0.0, 5.0)).check_active(omega),
          lambda: {"omega": W}, aliases=OMEGA),
    Entry("specs.Spec.dense_grid",
          lambda **kw: specs.Sensitivity(0.5, band=(1.0, np.inf)).dense_grid(**kw),
          lambda: {"omega_min": 0.1, "omega_max": 100.0, "per_decade": 10}),
    Entry("specs.Spec.holds", lambda **kw: specs.InputDisturbance(0.5).holds(**kw),
          lambda: {"omega": [1.0], "L": [[1 + 1j, 2 + 0j]], "P": [[1j, 1 + 0j]]},
          aliases=OMEGA),
    Entry("specs.Spec.closed_loop", lambda **kw: specs.ControlEffort(2.0).closed_loop(**kw),
          lambda: {"L": [[1 + 1j, 2 + 0j]], "G": [1 + 0j]}),
    Entry("specs.Spec.evaluate", lambda **kw: specs.InputDisturbance(0.5).evaluate(**kw),
          lambda: {"L": [[1 + 1j, 2 + 0j]], "P": [[1j, 1 + 0j]]}),
    Entry("specs.Tracking.from_models", specs.Tracking.from_models,
          lambda: {"upper": models()[0], "lower": models()[1], "omega": [1.0], "name": "t"},
          aliases=OMEGA),
    Entry("specs.Tracking.holds", lambda **kw: specs.Tracking(2.0).holds(**kw),
          lambda: {"omega": [1.0], "L": [[1 + 1j, 2 + 0j]]}, aliases=OMEGA),
    Entry("specs.tracking_model_parameters", specs.tracking_model_parameters,
          lambda: {"overshoot": 0.05, "settling_time": 0.08, "zero_factor": 5.0,
                   "pole_factor": 5.0, "band": 0.02}),
    Entry("specs.tracking_models", specs.tracking_models,
          lambda: {"overshoot": 0.05, "settling_time": 0.08, "zero_factor": 5.0,
                   "pole_factor": 5.0, "band": 0.02}),
    # -- bounds
    Entry("bounds.phase_grid", bounds.phase_grid, lambda: {"step": 5.0},
          aliases={"step": ("phase step",)}),
    Entry("bounds.compute_bounds", bounds.compute_bounds,
          lambda: {"templates": tpl(), "spec": specs.RobustStability(1.2),
                   "phases": bounds.phase_grid(10.0), "method": "auto", "on_infeasible": "raise"},
          allowed=DOMAIN),
    Entry("bounds.compute_all", bounds.compute_all,
          lambda: {"templates": tpl(), "specs": [specs.RobustStability(1.2)],
                   "phases": bounds.phase_grid(10.0), "method": "points",
                   "on_infeasible": "flag"},
          aliases={"specs": ("spec",)}, allowed=DOMAIN),
    Entry("bounds.combine", lambda bounds_, **kw: bounds.combine(bounds_, **kw),
          lambda: {"bounds_": [stab(), stab()], "name": "c", "on_infeasible": "warn"},
          aliases={"bounds_": ("bounds", "combine")}, allowed=DOMAIN),
    Entry("bounds.check_loop", bounds.check_loop,
          lambda: {"bounds": stab(), "L0": control.tf([5.0], [1.0, 1.0, 0.0]),
                   "templates": tpl(), "exact": None}),
    Entry("bounds.loop_margins", bounds.loop_margins,
          lambda: {"bounds": stab(), "L": np.array([2.0 - 1j, -0.5 - 0.2j, 0.1 - 0.01j]),
                   "exact": True}),
    Entry("bounds.loop_response", bounds.loop_response,
          lambda: {"L0": control.tf([5.0], [1.0, 1.0, 0.0]), "omega": W}, aliases=OMEGA),
    Entry("bounds.Bounds.intervals_at", lambda **kw: stab().intervals_at(**kw),
          lambda: {"phase_deg": [[-180.0, -90.0], [-200.0, 10.0], [-120.0, -179.0]]}),
    Entry("bounds.Bounds.index", lambda omega: stab().index(omega), lambda: {"omega": 2.0},
          aliases=OMEGA),
    Entry("bounds.Bounds.forbidden", lambda **kw: stab().forbidden(**kw),
          lambda: {"i": 1, "phase_deg": [-180.0, -90.0], "mag_db": [0.0, 3.0]}),
    Entry("bounds.Bounds.summary", lambda **kw: stab().summary(**kw),
          lambda: {"phases": (-180.0, -90.0)}),
    Entry("bounds.Bounds.to_dataframe", lambda joint: stab().to_dataframe(joint=joint),
          lambda: {"joint": 1}, aliases={"joint": ("column",)}),
    Entry("bounds.Bounds.from_dataframe", bounds.Bounds.from_dataframe,
          lambda: {"df": stab().to_dataframe(), "omega": W, "phases": stab().phases,
                   "spec": "stability"}, aliases=OMEGA),
    # -- robot
    Entry("arm.robot.TwoLinkArm", robot.TwoLinkArm,
          lambda: {"m1": 2.0, "m2": 3.0, "l1": 0.4, "l2": 0.6, "g": 9.8}),
    Entry("arm.robot.TwoLinkArm.scaled", lambda **kw: arm().scaled(**kw),
          lambda: {"factor": 1.2, "params": ("m1", "l2")}),
    *[
        Entry(f"arm.robot.TwoLinkArm.{m}", functools.partial(lambda m, **kw: getattr(arm(), m)(**kw), m),
              functools.partial(lambda names: {k: [0.1, 0.2] for k in names}, names))
        for m, names in [
            ("mass_matrix", ("q",)), ("coriolis", ("q", "qd")),
            ("mass_matrix_rate", ("q", "qd")), ("gravity", ("q",)),
            ("inverse_dynamics", ("q", "qd", "qdd")), ("forward_dynamics", ("q", "qd", "tau")),
            ("kinetic_energy", ("q", "qd")), ("potential_energy", ("q",)),
            ("forward_kinematics", ("q",)),
        ]
    ],
    Entry("arm.robot.TwoLinkArm.inverse_kinematics", lambda **kw: arm().inverse_kinematics(**kw),
          lambda: {"x": [0.5, 0.6], "y": [0.1, 0.0], "elbow": "up"},
          aliases={"x": ("point",), "y": ("point",)}),
    # -- simulate
    Entry("arm.simulate.simulate", simulate.simulate,
          lambda: {"arm": arm(), "torque_law": simulate.zero_torque, "t_span": (0.0, 0.01),
                   "q0": (-1.0, 0.5), "qd0": (0.0, 0.0), "t_eval": [0.0, 0.005, 0.01],
                   "method": "RK45", "rtol": 1e-6, "atol": 1e-8, "max_speed": 100.0,
                   "max_step": 0.01},
          aliases={"q0": ("q0",), "qd0": ("qd0",)}, allowed=DOMAIN),
    # -- paths
    Entry("arm.paths.joint_motion", paths.joint_motion,
          lambda: {"name": "m", "duration": 1.0, "q_start": (0.1, 0.2), "q_move": (0.3, 0.1),
                   "oscillations": (((0.1, 2, 0.0),), ()), "dt": 0.01}),
    Entry("arm.paths.identification_trajectories", paths.identification_trajectories,
          lambda: {"dt": 0.05}),
    Entry("arm.paths.validation_trajectory", paths.validation_trajectory, lambda: {"dt": 0.05}),
    Entry("arm.paths.ellipse_path", paths.ellipse_path,
          lambda: {"duration": 1.0, "dt": 0.01, "center": (0.68, 0.0), "semi_axes": (0.2, 0.1)}),
    Entry("arm.paths.arbitrary_path", paths.arbitrary_path, lambda: {"duration": 1.0, "dt": 0.01}),
    Entry("arm.paths.cartesian_to_joint", paths.cartesian_to_joint,
          lambda: {"arm": arm(), "path": ellipse(), "elbow": "down"},
          aliases={"arm": ("arm",)}),
    Entry("arm.paths.cartesian_test_trajectories", paths.cartesian_test_trajectories,
          lambda: {"arm": arm(), "duration": 1.0, "dt": 0.01, "elbow": "down"},
          aliases={"arm": ("arm",)}),
    Entry("arm.paths.summary_table", paths.summary_table, lambda: {"trajectories": [trajectory()]}),
    Entry("arm.paths.Trajectory", paths.Trajectory,
          lambda: {"t": [0.0, 1.0], "q": np.zeros((2, 2)), "qd": np.zeros((2, 2)),
                   "qdd": np.zeros((2, 2)), "name": "x"}),
    Entry("arm.paths.CartesianPath", paths.CartesianPath,
          lambda: {"t": [0.0, 1.0], "p": np.zeros((2, 2)), "pd": np.zeros((2, 2)),
                   "pdd": np.zeros((2, 2)), "name": "x"}),
    # -- io (writers write into a scratch folder)
    Entry("io.write_csv", _in_scratch(io.write_csv),
          lambda: {"df": stab().summary(), "name": "fuzz.csv"}),
    Entry("io.write_json", _in_scratch(io.write_json), lambda: {"obj": {"a": 1}, "name": "f.json"},
          aliases={"obj": ("json", "serialis")}),
    Entry("io.atomic_write_bytes", _in_scratch(io.atomic_write_bytes),
          lambda: {"path": io.Path(_scratch()) / "x.bin", "payload": b"x"}, skip=("path",)),
    Entry("io.round_significant", io.round_significant,
          lambda: {"obj": {"a": [1.23456789012345]}, "significant": 4}, skip=("obj",)),
    Entry("io.data_path", io.data_path, lambda: {"name": "paper.json"}),
    Entry("io.exists", io.exists, lambda: {"name": "paper.json"}),
    Entry("io.read_json", io.read_json, lambda: {"name": "paper.json"},
          allowed=(FileNotFoundError,)),
    Entry("io.read_csv", io.read_csv, lambda: {"name": "bounds.csv"},
          allowed=(FileNotFoundError,)),
    # -- paper
    Entry("paper.load", paper.load, lambda: {"path": None}, allowed=(OSError,)),
    Entry("paper.ElementInterval", paper.ElementInterval,
          lambda: {"name": "P11", "a": (0.6, 1.1), "b": (0.01, 30.0), "note": ""}),
    Entry("arm.robot.eq6_coriolis", robot.eq6_coriolis,
          lambda: {"arm": arm(), "q": [0.1, 0.2], "qd": [[0.3, 0.4], [0.1, 0.0]]}),
    Entry("paper.Paper.prefilter_tf", lambda joint: paper.load().prefilter_tf(joint),
          lambda: {"joint": 1}),
    # -- plotting (Nichols charts), all drawing into one reused axes
    Entry("plotting.nichols_grid", lambda **kw: plotting.nichols_grid(ax=_fresh_ax(), **kw),
          lambda: {"phase_range": (-270.0, -90.0), "mag_range": (-10.0, 10.0),
                   "levels_db": (0.0, 3.0)}),
    Entry("plotting.plot_templates", lambda **kw: plotting.plot_templates(**kw),
          lambda: {"tpl": tpl(), "ax": _fresh_ax(), "omega": [2.0]}, aliases=OMEGA),
    Entry("plotting.plot_bounds", lambda **kw: plotting.plot_bounds(**kw),
          lambda: {"bounds": {"stability": stab()}, "ax": _fresh_ax(), "omega": [2.0]},
          aliases=OMEGA),
    Entry("plotting.bound_polyline", plotting.bound_polyline, lambda: {"b": stab(), "i": 0}),
    Entry("plotting.plot_loop", lambda **kw: plotting.plot_loop(**kw),
          lambda: {"L0": control.tf([5.0], [1.0, 1.0, 0.0]), "ax": _fresh_ax(),
                   "omega": [1.0, 10.0], "marks": [2.0]}),
    Entry("plotting.plot_tracking_models", lambda **kw: plotting.plot_tracking_models(**kw),
          lambda: {"upper": models()[0], "lower": models()[1], "t_end": 0.2,
                   "ax": _fresh_ax(), "n": 50}),
    Entry("plotting.frequency_labels", plotting.frequency_labels, lambda: {"ax": _fresh_ax()}),
    Entry("plotting.save", _in_scratch(plotting.save),
          lambda: {"fig": axes().figure, "name": "fuzz"}),
    Entry("plotting.subplots", plotting.subplots,
          lambda: {"nrows": 1, "ncols": 2, "width": "double", "height": 2.0}),
    # -- plotting (time plots of the arm)
    Entry("plotting.plot_joint_response", plotting.plot_joint_response,
          lambda: {"df": simulate.simulate(arm(), simulate.zero_torque, (0.0, 0.01), (0.1, 0.2)),
                   "columns": (("q1", "q2"),), "labels": ["q (rad)"]}),
    Entry("plotting.plot_arm_poses", plotting.plot_arm_poses,
          lambda: {"arm": arm(), "q": trajectory().q, "n_poses": 3}),
    Entry("plotting.plot_energy", plotting.plot_energy,
          lambda: {"t": [0.0, 1.0, 2.0], "energy": [1.0, 1.0, 1.1]}),
    Entry("plotting.plot_mass_matrix_check", plotting.plot_mass_matrix_check,
          lambda: {"q2": [0.0, 1.0], "eigenvalues": [[0.1, 1.0], [0.2, 0.9]]}),
    # -- records
    Entry("arm.records.check_record", records.check_record,
          lambda: {"t": record()[0], "u": record()[1], "y": record()[2]},
          aliases={"t": ("length",), "u": ("length",), "y": ("length",)}),
    Entry("arm.records.finite_fourier", records.finite_fourier,
          lambda: {"t": record()[0], "x": record()[1], "w": [1.0, 3.0]}, aliases={"x": ("t",)}),
    Entry("arm.records.default_frequencies", records.default_frequencies,
          lambda: {"t": record()[0], "u": record()[1], "n": 20, "rel_level": 1e-3},
          aliases={"u": ("x",)}),
    Entry("arm.records.check_band", records.check_band,
          lambda: {"freqs": [1.0, 2.0, 3.0, 4.0]}),
    # -- identify (entry points of the record-level functions)
    Entry("arm.identify.simulate_integrator_lag", identify.simulate_integrator_lag,
          lambda: {"t": record()[0], "u": record()[1], "a": 1.0, "b": 2.0, "y0": 0.0,
                   "yd0": 0.0}),
    Entry("arm.identify.fit_percent", identify.fit_percent,
          lambda: {"y": [1.0, 2.0, 3.0], "yhat": [1.1, 2.0, 2.9]}),
    Entry("arm.identify.mode_growth", identify.mode_growth, lambda: {"b": [0.5, -1.0], "T": 2.0}),
    Entry("arm.identify.integrator_lag_response", identify.integrator_lag_response,
          lambda: {"w": [1.0, 2.0], "a": 1.0, "b": 2.0}),
    Entry("arm.identify.response_fit_percent", identify.response_fit_percent,
          lambda: {"G": [1 + 1j, 2 + 0j], "G_hat": [1 + 1j, 2.1 + 0j]}),
    Entry("arm.linearize.torque_record", linearize.torque_record,
          lambda: {"arm": arm(), "trajectory": trajectory(), "gravity": "compensate"}),
    # -- controllers
    Entry("controllers.PID", controllers.PID, lambda: {"kp": 1.0, "ki": 0.5, "kd": 0.1}),
    Entry("controllers.LagLead", controllers.LagLead,
          lambda: {"K": 1.0, "T1": 0.1, "T2": 0.01, "a": 100.0}),
    Entry("controllers.Prefilter", controllers.Prefilter, lambda: {"p1": 10.0, "p2": 100.0}),
    Entry("controllers.from_dict", controllers.from_dict,
          lambda: {"d": controllers.PID(1.0, 0.5, 0.1).to_dict()}),
    Entry("controllers.FilteredPID", controllers.FilteredPID,
          lambda: {"kp": 1.0, "ki": 0.5, "kd": 0.1, "tau": 0.01}),
    Entry("controllers.Rational", controllers.Rational,
          lambda: {"kc": 2.0, "zeros": [1.0], "poles": [10.0, 20.0],
                   "complex_zeros": [(3.0, 0.5)], "complex_poles": [(30.0, 0.7)],
                   "integrators": 1}),
    Entry("controllers.Rational.from_coefficients", controllers.Rational.from_coefficients,
          lambda: {"num": [1.0, 3.0], "den": [1.0, 5.0, 6.0], "tol": 1e-9}),
    # -- structures
    Entry("structures.FixedStructure", structures.FixedStructure,
          lambda: {"zeros": 1, "poles": 2, "complex_zeros": 0, "complex_poles": 1,
                   "integrators": 0, "zeta_range": (0.1, 1.0), "lead_lag": None,
                   "name": "s"}),
    Entry("structures.FixedStructure.lead", structures.FixedStructure.lead,
          lambda: {"max_ratio": 100.0}),
    Entry("structures.FixedStructure.lag", structures.FixedStructure.lag,
          lambda: {"max_ratio": 100.0}),
    Entry("structures.FixedStructure.coefficients",
          lambda **kw: structures.FixedStructure(zeros=1, poles=2).coefficients(**kw),
          lambda: {"X": [[0.0, 1.0, 2.0]]}),
    Entry("structures.PIDStructure", structures.PIDStructure,
          lambda: {"kind": "pid", "zeros": "any", "derivative_filter": "free"}),
]

# ---------------------------------------------------------------------- mimo, design objects
G2 = (controllers.PID(2.0, 0.5, 0.5), controllers.PID(3.0, 0.5, 0.5))
TU = control.tf([1.2], [0.2, 1.0])
TL = control.tf([0.8], [0.05, 0.5, 1.0])


@functools.cache
def pm():
    a = np.array([[[1.0, 0.2], [0.1, 2.0]], [[1.2, 0.3], [0.2, 2.5]], [[0.9, 0.1], [0.15, 1.8]]])
    return mimo.PlantMatrix.from_integrator_lag(a, a + 1.0)


def _fit_table():
    return pd.DataFrame({"trajectory": ["m1"] * 4, "element": ["P11", "P12", "P21", "P22"],
                         "a": [1.0, 0.2, 0.1, 2.0], "b": [2.0, 1.0, 1.0, 3.0]})


@functools.cache
def ball():
    return bounds.compute_all(tpl(), [specs.RobustStability(1.2)])


def _pid():
    return controllers.PID(10.0, 1.0, 2.0)


def _doc():
    rec = document.loop_record(_pid(), controllers.Prefilter(2.0, 20.0),
                             pd.DataFrame({"omega": W, "margin_db": [1.0, 2.0, 3.0]}))
    return document.design_document({1: rec})


DESIGN = (design.InfeasibleDesignError,)
MIMO = (mimo.SingularPlantError,)

ENTRIES += [
    # -- controllers (methods)
    Entry("controllers.PID.pi", controllers.PID.pi, lambda: {"kp": 1.0, "ki": 0.5}),
    Entry("controllers.PID.pd", controllers.PID.pd, lambda: {"kp": 1.0, "kd": 0.5}),
    Entry("controllers.PID.freqresp", lambda **kw: _pid().freqresp(**kw), lambda: {"omega": W},
          aliases=OMEGA),
    Entry("controllers.PID.as_lag_lead", lambda **kw: _pid().as_lag_lead(**kw),
          lambda: {"a": 100.0}),
    Entry("controllers.LagLead.freqresp",
          lambda **kw: controllers.LagLead(1.0, 0.1, 0.01, 100.0).freqresp(**kw),
          lambda: {"omega": W}, aliases=OMEGA),
    Entry("controllers.Prefilter.freqresp",
          lambda **kw: controllers.Prefilter(2.0, 20.0).freqresp(**kw), lambda: {"omega": W},
          aliases=OMEGA),
    Entry("controllers.as_controller",
          lambda **kw: controllers.as_controller(**kw).freqresp(W),
          lambda: {"obj": _tf(), "name": "G", "numbers": False},
          aliases={"obj": ("G", "controller")}),
    Entry("controllers.Controller.tf",
          lambda obj: controllers.as_controller(obj, "G").tf(), lambda: {"obj": _pid()},
          aliases={"obj": ("G",)}),
    # -- mimo
    Entry("mimo.integrator_lag_coefficients", mimo.integrator_lag_coefficients,
          lambda: {"a": [[1.0, 0.1], [0.1, 1.0]], "b": [[1.0, 1.0], [1.0, 1.0]]}),
    Entry("mimo.PlantMatrix.from_elements", mimo.PlantMatrix.from_elements,
          lambda: {"elements": [[_elem(), 0], [None, _elem()]], "n_random": 2, "seed": 0,
                   "corners": True, "nominal": "nominal", "edge_points": 0}),
    Entry("mimo.PlantMatrix.from_integrator_lag", mimo.PlantMatrix.from_integrator_lag,
          lambda: {"a": pm().a, "b": pm().b, "labels": ["x", "y", "z"], "nominal": 1,
                   "names": [["A", "B"], ["C", "D"]]}),
    Entry("mimo.PlantMatrix.from_fit_table", mimo.PlantMatrix.from_fit_table,
          lambda: {"table": _fit_table(), "label": "trajectory", "nominal": 0}),
    Entry("mimo.PlantMatrix.from_transfer_functions", mimo.PlantMatrix.from_transfer_functions,
          lambda: {"samples": [[[_tf(), 0.0], [0.0, _tf()]]], "labels": None, "nominal": 0,
                   "names": None}),
    Entry("mimo.PlantMatrix.subset", lambda **kw: pm().subset(**kw), lambda: {"index": [0, 2]}),
    Entry("mimo.PlantMatrix.describe_sample", lambda **kw: pm().describe_sample(**kw),
          lambda: {"k": 1}),
    Entry("mimo.PlantMatrix.freqresp", lambda **kw: pm().freqresp(**kw), lambda: {"omega": W},
          aliases=OMEGA),
    Entry("mimo.PlantMatrix.nominal_response", lambda **kw: pm().nominal_response(**kw),
          lambda: {"omega": W}, aliases=OMEGA),
    Entry("mimo.PlantMatrix.element", lambda **kw: pm().element(**kw),
          lambda: {"i": 0, "j": 1, "k": 2}),
    *[Entry(f"mimo.{f}", getattr(mimo, f), lambda: {"P": pm(), "omega": W}, aliases=OMEGA,
            allowed=MIMO)
      for f in ("equivalent_plants", "equivalent_shift", "shift_summary", "coupling_ratios")],
    Entry("mimo.inverse_response", mimo.inverse_response,
          lambda: {"P": pm(), "omega": W, "rcond": 1e-10}, aliases=OMEGA, allowed=MIMO),
    Entry("mimo.element_templates", mimo.element_templates,
          lambda: {"P": pm(), "omega": W, "i": 0, "j": 1, "name": "x"}, aliases=OMEGA),
    Entry("mimo.equivalent_templates", mimo.equivalent_templates,
          lambda: {"P": pm(), "omega": W, "i": 1, "name": "x"}, aliases=OMEGA, allowed=MIMO),
    Entry("mimo.coupling_deltas", mimo.coupling_deltas,
          lambda: {"P": pm(), "tau": 0.1, "upper": [1.0, TU], "omega": W}, aliases=OMEGA,
          allowed=MIMO),
    Entry("mimo.coupling_bounds", mimo.coupling_bounds,
          lambda: {"P": pm(), "tau": {(0, 1): 0.1, (1, 0): 0.2}, "upper": 1.0, "omega": W},
          aliases=OMEGA, allowed=MIMO),
    Entry("mimo.diagonal_coupling", mimo.diagonal_coupling,
          lambda: {"P": pm(), "delta": np.full((3, 2), 0.5), "tau": 0.1, "omega": W},
          aliases=OMEGA, allowed=MIMO),
    Entry("mimo.back_out_tau", mimo.back_out_tau,
          lambda: {"P": pm(), "delta": np.full((3, 2), 0.5), "upper": 1.0, "omega": W},
          aliases=OMEGA, allowed=MIMO),
    Entry("mimo.fit_tau_shape", mimo.fit_tau_shape,
          lambda: {"omega": W, "tau": [0.1, 0.3, 0.5], "shape": "constant"}, aliases=OMEGA),
    Entry("mimo.closed_loop", mimo.closed_loop,
          lambda: {"P": pm(), "G": G2, "F": None, "omega": W, "return_complex": False},
          aliases=OMEGA, allowed=MIMO),
    Entry("mimo.coupling_table", mimo.coupling_table,
          lambda: {"P": pm(), "G": G2, "F": [1.0, TU], "omega": W, "tau": 0.1},
          aliases=OMEGA, allowed=MIMO),
    Entry("mimo.loop_sensitivity", mimo.loop_sensitivity,
          lambda: {"P": pm(), "G": G2, "omega": W}, aliases=OMEGA, allowed=MIMO),
    Entry("mimo.characteristic_polynomials", mimo.characteristic_polynomials,
          lambda: {"P": pm(), "G": G2, "rtol": 1e-12}),
    Entry("mimo.robustly_stable", mimo.robustly_stable, lambda: {"P": pm(), "G": G2}),
    Entry("mimo.equivalent_plant", lambda **kw: mimo.equivalent_plant(**kw).response(1j * W, sample=1),
          lambda: {"P": pm(), "i": 1, "name": "q22"}),
    Entry("mimo.sequential_plant",
          lambda **kw: mimo.sequential_plant(**kw).response(1j * W, sample=1),
          lambda: {"P": pm(), "closed": 0, "controller": G2[0], "name": "x"},
          aliases={"controller": ("G",)}),
    Entry("mimo.loop_family", mimo.loop_family,
          lambda: {"plant": mimo.equivalent_plant(pm(), 0), "P": pm()}),
    Entry("mimo.design_loops", mimo.design_loops,
          lambda: {"P": pm(), "spec_sets": {0: [specs.RobustStability(1.3)],
                                            1: [specs.RobustStability(1.3)]},
                   "omega": W, "structures": {0: structures.PIDStructure(kind="pd"),
                                              1: structures.PIDStructure(kind="pd")},
                   "method": "sequential", "order": (1, 0), "first_plant": "element",
                   "refine": 0, "maxiter": 3, "popsize": 4, "rounds": 1},
          aliases={**OMEGA, "spec_sets": ("spec",), "structures": ("structure",)},
          allowed=DESIGN + DOMAIN),
    # -- design
    Entry("analysis.gain_margins", analysis.gain_margins,
          lambda: {"bounds": ball(), "L0": control.tf([5.0], [1.0, 1.0, 0.0])}),
    Entry("analysis.loop_margins", analysis.loop_margins,
          lambda: {"b": stab(), "L0": _pid().freqresp(W) * tpl().nominal}),
    Entry("analysis.robust_stability_peak", analysis.robust_stability_peak,
          lambda: {"family": tpl(), "controller": _pid(), "omega": W, "members": [0, 1],
                   "samples": None}, aliases=OMEGA),
    Entry("design.optimal_pid", design.optimal_pid,
          lambda: {"templates": tpl(), "bounds": ball(), "plant": None, "structure": "pd",
                   "zeros": "real", "derivative_filter": None, "samples": None,
                   "stability_margin": 1.3, "dense_omega": W, "zero_range": (0.5, 10.0),
                   "gain_range_db": (-60.0, 60.0), "seed": 0, "maxiter": 1, "popsize": 2,
                   "polish": False},
          aliases={"dense_omega": ("frequenc",)}, allowed=DESIGN),
    Entry("design.optimal_controller", design.optimal_controller,
          lambda: {"templates": tpl(), "bounds": ball(), "plant": plant(),
                   "structure": structures.FixedStructure(zeros=1, poles=1),
                   "margin_db": 0.1, "stability_margin": 1.3, "omega_hf": 100.0,
                   "zero_range": (0.5, 10.0), "gain_range_db": (-60.0, 60.0),
                   "min_gain_reduction_db": None, "pole_margin": None, "dense_omega": W,
                   "seed": 0, "maxiter": 1, "popsize": 2, "polish": False, "rounds": 1},
          aliases={"dense_omega": ("frequenc",)}, allowed=DESIGN),
    Entry("design.PIDDesign.from_controller", design.PIDDesign.from_controller,
          lambda: {"controller": _pid(), "templates": tpl(), "bounds": ball(),
                   "stability_margin": 1.3, "margin_db": 0.0, "samples": None, "info": None}),
    Entry("verify.verify_design", verify.verify_design,
          lambda: {"controller": _pid(), "templates": tpl(), "bounds": ball(),
                   "stability_margin": 1.3, "margin_db": 0.0, "rs_margin_db": 0.05,
                   "pole_margin": None, "extra_specs": (), "samples": None, "chunk": 64}),
    Entry("verify.crossover_frequency", verify.crossover_frequency,
          lambda: {"controller": _pid(), "family": tpl(), "omega_lo": 0.1, "omega_hi": 100.0,
                   "samples": None}),
    Entry("verify.verify_grid", verify.verify_grid,
          lambda: {"omega_design": W, "crossover": 20.0}),
    Entry("verify.stability_limit", verify.stability_limit, lambda: {"bounds": ball()}),
    Entry("prefilter.design_prefilter", prefilter.design_prefilter,
          lambda: {"family": tpl(), "controller": _pid(), "tu": TU, "tl": TL,
                   "omega": [0.1, 0.3, 1.0], "p_range": (0.1, 100.0), "samples": None},
          aliases=OMEGA, allowed=DESIGN),
    Entry("step_choice.choose_by_steps", step_choice.choose_by_steps,
          lambda: {"candidates": [design.PIDDesign.from_controller(_pid(), tpl(), ball(),
                                                                   stability_margin=1.3)],
                   "tu": TU, "tl": TL, "t": np.linspace(0.0, 8.0, 81), "overshoot": 0.5,
                   "settling_time": 6.0, "band": 0.5, "prefilter_omega": [0.1, 0.3, 1.0]},
          aliases={"prefilter_omega": ("omega", "frequenc"), "tu": ("tracking",),
                   "tl": ("tracking",)}, allowed=DESIGN),
    Entry("prefilter.prefilter_margin", prefilter.prefilter_margin,
          lambda: {"family": tpl(), "controller": _pid(),
                   "prefilter": controllers.Prefilter(2.0, 20.0), "tu": TU, "tl": TL,
                   "omega": [0.1, 0.3, 1.0], "samples": None}, aliases=OMEGA),
    Entry("analysis.step_envelopes", analysis.step_envelopes,
          lambda: {"family": tpl(), "controller": _pid(),
                   "prefilter": controllers.Prefilter(2.0, 20.0), "tu": TU, "tl": TL,
                   "t": np.linspace(0.0, 1.0, 11), "members": [0, 4], "samples": None}),
    Entry("analysis.step_summary", analysis.step_summary,
          lambda: {"env": pd.DataFrame({"t": [0.0, 1.0, 2.0], "y_min": [0.0, 0.9, 1.0],
                                        "y_max": [0.0, 1.1, 1.0], "excess": [0.0, 0.1, 0.0]}),
                   "settling_time": 1.5, "band": 0.02}),
    Entry("design.assess", design.assess,
          lambda: {"controller": _pid(), "templates": tpl(), "bounds": ball(),
                   "dense_omega": W, "samples": None}, aliases={"dense_omega": ("frequenc",)}),
    Entry("document.loop_record", document.loop_record,
          lambda: {"controller": _pid(), "prefilter": controllers.Prefilter(2.0, 20.0),
                   "margins": pd.DataFrame({"omega": W, "margin_db": [1.0, np.inf, 3.0]})}),
    Entry("document.design_document", document.design_document,
          lambda: {"loops": {1: {"kp": 1.0}}, "family": "paper"}),
    Entry("document.read_design", document.read_design, lambda: {"doc": _doc()}),
]

# ---------------------------------------------------------------------- interactive, analysis
def _factory(mu, scale):
    return [specs.RobustStability(mu)]


@functools.cache
def problem():
    return interactive.ShaperProblem("toy", tpl(), _factory, tracking=(TU, TL),
                                     dense_omega=W, curve_omega=W)


ENTRIES += [
    Entry("interactive.ShaperProblem", interactive.ShaperProblem,
          lambda: {"name": "toy", "templates": tpl(), "spec_factory": _factory,
                   "samples": None, "tracking": (TU, TL), "prefilter_omega": [0.5, 1.0],
                   "paper": _pid(), "optimum": None, "stability_margin": 1.3,
                   "disturbance_scale": 1.0, "dense_omega": W, "curve_omega": W},
          aliases={"spec_factory": ("spec",)}, allowed=DOMAIN),
    Entry("interactive.ShaperProblem.recompute_bounds",
          lambda **kw: problem().recompute_bounds(**kw),
          lambda: {"stability_margin": 1.2, "disturbance_scale": 1.0}, allowed=DOMAIN),
    Entry("interactive.shaper_state", interactive.shaper_state,
          lambda: {"problem": problem(), "K": 10.0, "T1": 0.1, "T2": 1.0, "a": 100.0,
                   "pid_limit": True}),
    Entry("interactive.check_for_save", interactive.check_for_save,
          lambda: {"problem": problem(), "controller": _pid(), "stability_margin": 1.2,
                   "disturbance_scale": 1.0, "pole_margin": 0.01}),
    Entry("interactive.parameter_slider", interactive.parameter_slider,
          lambda: {"label": "K", "value": 10.0, "lo": 0.0, "hi": 2.0, "step": 0.005,
                   "unit": ""}),
    Entry("analysis.step_metrics", analysis.step_metrics,
          lambda: {"tf": control.tf([1.0], [1.0, 1.0]), "t_end": 5.0, "n": 200, "band": 0.02}),
    Entry("analysis.crossover_frequencies", analysis.crossover_frequencies,
          lambda: {"omega": [0.1, 1.0, 10.0], "L": [10.0 + 0j, 1.0 + 0j, 0.1 + 0j]},
          aliases=OMEGA),
    Entry("analysis.characteristic_roots", analysis.characteristic_roots,
          lambda: {"char": [[1.0, 2.0, 1.0]]}),
    Entry("analysis.closed_loop_poles", analysis.closed_loop_poles,
          lambda: {"family": plant(), "controller": _pid().tf(), "samples": plant().grid(3)}),
    Entry("analysis.stability_summary", analysis.stability_summary,
          lambda: {"family": tpl(), "controller": _pid(), "samples": None, "poles": True}),
    Entry("analysis.bounds_set", analysis.bounds_set,
          lambda: {"bounds": ball(), "name": "bounds"}),
    Entry("analysis.family_response", analysis.family_response,
          lambda: {"family": tpl(), "omega": W, "samples": None, "members": [0, 2]},
          aliases=OMEGA),
    Entry("analysis.family_loops", analysis.family_loops,
          lambda: {"plant": plant(), "samples": plant().grid(3), "controller": _pid().tf(),
                   "omega": W}, aliases=OMEGA),
    Entry("analysis.worst_case", analysis.worst_case,
          lambda: {"spec": specs.RobustStability(1.2), "plant": plant(),
                   "samples": plant().grid(3), "controller": _pid().tf(), "omega": W},
          aliases=OMEGA),
    Entry("analysis.peak", analysis.peak,
          lambda: {"table": pd.DataFrame({"ratio": [0.5, 1.2]}), "column": "ratio"}),
    Entry("analysis.shift_to_margin", analysis.shift_to_margin,
          lambda: {"bounds": stab(), "L0": control.tf([5.0], [1.0, 1.0, 0.0]),
                   "target_db": 3.0}),
]

# ---------------------------------------------------------------------- identify (the fits)
@functools.cache
def mimo_model():
    return identify.MimoIntegratorLag(a=[[1.0, 0.2], [0.1, 2.0]], b=[[1.0, 2.0], [1.5, 3.0]])


@functools.cache
def mimo_record():
    t = np.linspace(0.0, 4.0, 401)
    u = np.column_stack([np.sin(3.0 * t), np.sin(1.3 * t) * t])
    return t, u, mimo_model().simulate(t, u)


def _hull():
    return pd.DataFrame({"element": ["P11", "P11", "P22"], "a": [1.0, 1.2, 2.0],
                         "b": [1.0, 2.0, 3.0]})


WF = [1.0, 2.0, 3.0, 5.0]
ENTRIES += [
    Entry("arm.identify.fit_integrator_lag", identify.fit_integrator_lag,
          lambda: {"t": record()[0], "u": record()[1], "y": record()[2], "freqs": WF,
                   "start": "free"},
          aliases={"t": ("length",), "u": ("length",), "y": ("length",)}),
    Entry("arm.identify.fit_mimo_integrator_lag", identify.fit_mimo_integrator_lag,
          lambda: {"t": mimo_record()[0], "u": mimo_record()[1], "y": mimo_record()[2],
                   "freqs": WF, "max_condition": 30.0, "start": "free"},
          aliases={"t": ("length",), "u": ("length",), "y": ("length",)}),
    Entry("arm.identify.input_condition_number", identify.input_condition_number,
          lambda: {"t": mimo_record()[0], "u": mimo_record()[1], "freqs": WF}),
    Entry("arm.identify.MimoIntegratorLag", identify.MimoIntegratorLag,
          lambda: {"a": [[1.0, 0.2], [0.1, 2.0]], "b": [[1.0, 2.0], [1.5, 3.0]]}),
    Entry("arm.identify.MimoIntegratorLag.element", lambda **kw: mimo_model().element(**kw),
          lambda: {"i": 0, "j": 1}),
    Entry("arm.identify.MimoIntegratorLag.frequency_response",
          lambda **kw: mimo_model().frequency_response(**kw), lambda: {"w": WF}),
    Entry("arm.identify.MimoIntegratorLag.simulate", lambda **kw: mimo_model().simulate(**kw),
          lambda: {"t": mimo_record()[0], "u": mimo_record()[1], "y0": (0.1, 0.2)}),
    Entry("arm.identify.fit_frequency_response", identify.fit_frequency_response,
          lambda: {"w": WF, "G": identify.integrator_lag_response(WF, 1.0, 2.0)}),
    Entry("arm.identify.equivalent_diagonal_response", identify.equivalent_diagonal_response,
          lambda: {"model": mimo_model(), "w": WF}),
    Entry("arm.identify.equivalent_diagonal_fit", identify.equivalent_diagonal_fit,
          lambda: {"model": mimo_model(), "w": WF}),
    Entry("arm.linearize.interval_hull", linearize.interval_hull, lambda: {"fits": _hull()}),
    Entry("arm.linearize.compare_intervals", linearize.compare_intervals,
          lambda: {"hull": linearize.interval_hull(_hull()), "published": {"P11": _elem()}}),
    Entry("arm.linearize.identify_trajectories", linearize.identify_trajectories,
          lambda: {"arm": arm(), "trajectories": [trajectory()], "gravity": "compensate",
                   "start": "rest", "max_condition": 1e4}),
    Entry("arm.linearize.gate_fits", linearize.gate_fits,
          lambda: {"fits": pd.DataFrame({"trajectory": ["m"] * 4,
                                         "element": ["P11", "P12", "P21", "P22"],
                                         "fit_percent": [90.0, 80.0, 40.0, 95.0]}),
                   "min_fit": 50.0}),
    Entry("arm.linearize.gravity_stiffness", linearize.gravity_stiffness,
          lambda: {"arm": arm(), "q": [[0.1, 0.2], [-0.3, 0.4]], "step": 1e-5},
          aliases={"arm": ("arm",)}),
    Entry("arm.linearize.pendulum_frequencies", linearize.pendulum_frequencies,
          lambda: {"arm": arm(), "q": [[0.1, 0.2], [-0.3, 0.4]]}),
    Entry("arm.linearize.inertia_gain_ranges", linearize.inertia_gain_ranges,
          lambda: {"arm": arm(), "q": [[0.1, 0.2], [-0.3, 0.4]]}),
    Entry("arm.linearize.validation_table", linearize.validation_table,
          lambda: {"arm": arm(), "models": {"m": mimo_model()}, "trajectory": trajectory(),
                   "gravity": "compensate"}),
]


# the PD closed loop of the identified models (qftlab.analysis)
def _cl_model():
    return {"m": mimo_model()}


def _pd():
    return validation.pd_gains([0.5, 0.2])


@functools.cache
def _clv():
    return validation.closed_loop_validation(mimo_model(), _cl_model(), _cl_traj(), *_pd())


ENTRIES += [
    Entry("arm.validation.pd_gains", validation.pd_gains,
          lambda: {"inertia": [0.5, 0.2], "omega_n": 10.0, "zeta": 0.7}),
    Entry("arm.linearize.box_centre_model", linearize.box_centre_model,
          lambda: {"elements": paper.load().elements}),
    Entry("arm.validation.closed_loop_validation", validation.closed_loop_validation,
          lambda: {"plant": mimo_model(), "models": _cl_model(), "trajectory": _cl_traj(),
                   "kp": _pd()[0], "kd": _pd()[1], "method": "RK45", "rtol": 1e-5,
                   "atol": 1e-7, "q0": None, "qd0": None, "merge_rtol": 1e-4},
          aliases={"trajectory": ("trajectory",)}, allowed=DOMAIN),
    Entry("arm.validation.ClosedLoopValidation.coverage", lambda **kw: _clv().coverage(**kw),
          lambda: {"names": ["m"]}),
]

# ---------------------------------------------------------------------- the nonlinear closed loop
def _cl_traj():
    return paths.cartesian_to_joint(arm(), paths.ellipse_path(duration=0.05, dt=0.005))


def _cl_pids():
    return {1: controllers.PID(1.8e4, 1.4e5, 290.0), 2: controllers.PID(1.5e4, 2.5e3, 210.0)}


def _cl_filters():
    return {1: controllers.Prefilter(60.0, 240.0), 2: controllers.Prefilter(50.0, 120.0)}


def _cl_laws():
    return [laws.joint_law(controllers.PID(1.8e4, 1.4e5, 290.0)),
            laws.joint_law({"kp": 1.5e4, "ki": 2.5e3, "kd": 210.0, "tau": 1e-3})]


def _cl_realizations():
    return [laws.prefilter_realization(f) for f in _cl_filters().values()]


def _cl_command():
    return laws.PrefilteredCommand(_cl_traj(), _cl_realizations())


ENTRIES += [
    Entry("arm.simulate.closed_loop", simulate.closed_loop,
          lambda: {"arm": arm(), "trajectory": _cl_traj(), "controllers": _cl_pids(),
                   "prefilters": _cl_filters(), "gain_scale": 1.0, "integral0": "zero",
                   "t_eval": [0.0, 0.02, 0.04], "method": "rosenbrock", "step": 4e-3,
                   "rtol": 1e-6, "atol": 1e-9, "max_speed": 100.0},
          aliases={"t_eval": ("times",)}, allowed=DOMAIN),
    Entry("arm.simulate.ClosedLoop",
          lambda **kw: simulate.ClosedLoop(**kw).rhs_jacobian(0.01, np.zeros(8)),
          lambda: {"arm": arm(), "laws": _cl_laws(), "command": _cl_command()}),
    Entry("arm.simulate.step_schedule", simulate.step_schedule,
          lambda: {"t0": 0.0, "t1": 0.5, "step": 4e-3}),
    Entry("arm.simulate.run_metrics", simulate.run_metrics,
          lambda: {"frame": simulate.closed_loop(arm(), _cl_traj(), _cl_pids(), _cl_filters())}),
    Entry("arm.simulate.run_scaled", simulate.run_scaled,
          lambda: {"controllers": _cl_pids(), "prefilters": _cl_filters(),
                   "trajectory": _cl_traj(), "arm_params": {"m1": 2.0, "m2": 3.0},
                   "kw": {"rtol": 1e-6}},
          aliases={"kw": ("rtol", "atol", "method", "t_eval", "integral0", "gain_scale",
                          "max_speed", "step", "keyword")},
          allowed=DOMAIN),
    Entry("arm.simulate.run_batch", simulate.run_batch,
          lambda: {"controllers": _cl_pids(), "prefilters": _cl_filters(),
                   "trajectory": _cl_traj(), "arms": [{"m1": 2.0}, {"m2": 2.5}],
                   "kw": {"step": 4e-3}},
          aliases={"kw": ("rtol", "atol", "method", "t_eval", "integral0", "gain_scale",
                          "max_speed", "step", "keyword")},
          allowed=DOMAIN),
    # -- the laws, prefilters and the command of the closed loop
    Entry("arm.laws.joint_law", laws.joint_law,
          lambda: {"controller": {"kp": 1.0, "ki": 0.5, "kd": 0.1, "tau": 0.01},
                   "name": "controller"}),
    Entry("arm.laws.prefilter_realization", laws.prefilter_realization,
          lambda: {"prefilter": {"num": [2.0, 100.0], "den": [1.0, 12.0, 100.0]},
                   "name": "prefilter"}),
    Entry("arm.laws.PrefilteredCommand", laws.PrefilteredCommand,
          lambda: {"trajectory": _cl_traj(), "prefilters": _cl_realizations()}),
    Entry("arm.laws.PrefilteredCommand.values", lambda **kw: _cl_command().values(**kw),
          lambda: {"t": [0.0, 0.013, 0.05]}),
    Entry("arm.laws.Reference", laws.Reference,
          lambda: {"t": _cl_traj().t, "q": _cl_traj().q, "qd": _cl_traj().qd}),
    Entry("arm.laws.expm_taylor", laws.expm_taylor, lambda: {"M": [[0.0, 1.0], [-4.0, -2.0]]}),
    Entry("arm.laws.two_joints", laws.two_joints,
          lambda: {"objs": [1, 2], "name": "objs", "example": "x"}),
]
EXEMPT_CLOSED_LOOP = {"arm.simulate.RUN_METRICS": "a constant (the metric names)",
                      "arm.simulate.DEFAULT_STEP": "a constant (the fixed step, s)",
                      "arm.simulate.ROS4": "a constant (the integrator's coefficients)",
                      "arm.laws.JointLaw": "a record built by joint_law",
                      "arm.laws.PrefilterRealization": "a record built by "
                                                       "prefilter_realization",
                      "arm.laws.QUINTIC_HERMITE": "a constant (a basis)",
                      "arm.nonlinear.ERROR_TARGETS": "a constant (the paper's error levels)",
                      "arm.nonlinear.MONTE_CARLO_BOX": "a constant (the campaign's box)",
                      "arm.nonlinear.campaign_designs": "takes no arguments",
                      "arm.nonlinear.read_campaign": "reads the committed data files; its "
                                                     "designs check is tested in "
                                                     "test_nonlinear_campaign.py",
                      "arm.nonlinear.main": "the command line (argparse answers bad "
                                            "arguments by exiting)"}


# ---------------------------------------------------------------------- analysis: design checks
def _cl_path():
    return paths.ellipse_path(duration=0.05, dt=0.005)


def _design2():
    return {j: (_cl_pids()[j], _cl_filters()[j]) for j in (1, 2)}


@functools.cache
def _mc_table():
    return nonlinear.monte_carlo(_design2(), n=2, seed=0, paths_=[_cl_path()],
                                 box={"m1": (0.9, 1.1)}, corners=True).assign(design="d")


def _check_args():
    return {"controllers": {1: _pid()}, "families": {1: tpl()},
            "spec_sets": {1: [specs.RobustStability(1.2)]}, "omega": W, "dense_omega": W,
            "prefilters": {1: controllers.Prefilter(2.0, 20.0)}, "tracking_models": (TU, TL),
            "band_omega": [0.5, 1.0], "plant_matrix": None, "tau": None,
            "coupling_omega": None, "label": "loop"}


@functools.cache
def _check_table():
    return dcheck.check_design(**_check_args())


@functools.cache
def _step_table():
    return analysis.step_envelopes(tpl(), _pid(), controllers.Prefilter(2.0, 20.0), TU, TL,
                                   np.linspace(0.0, 1.0, 11))


ENTRIES += [
    Entry("design_check.tracking_band", dcheck.tracking_band,
          lambda: {"family": tpl(), "controller": _pid(),
                   "prefilter": controllers.Prefilter(2.0, 20.0), "tu": TU, "tl": TL,
                   "omega": W, "samples": None}, aliases=OMEGA),
    Entry("design_check.check_design", dcheck.check_design, _check_args,
          aliases={"dense_omega": ("frequenc",), "band_omega": ("frequenc",)}),
    Entry("design_check.check_summary", dcheck.check_summary,
          lambda: {"table": _check_table(), "label": "loop"},
          aliases={"label": ("check_design table",)}),
    Entry("design_check.envelopes", dcheck.envelopes,
          lambda: {"family": tpl(), "controller": _pid(),
                   "prefilter": controllers.Prefilter(2.0, 20.0), "tu": TU, "tl": TL,
                   "omega": W, "t": np.linspace(0.0, 1.0, 11), "step_members": [0, 3],
                   "samples": None}, aliases=OMEGA),
    Entry("design_check.coupled_check", dcheck.coupled_check,
          lambda: {"P": pm(), "controllers": {1: G2[0], 2: G2[1]},
                   "prefilters": {1: controllers.Prefilter(2.0, 20.0),
                                  2: controllers.Prefilter(2.0, 20.0)},
                   "omega": W, "dense_omega": W, "stability_margin": 1.2,
                   "disturbance": {1: 0.9, 2: 0.9}, "tracking_models": (TU, TL),
                   "tau": {(0, 1): 0.5, (1, 0): 0.5}, "step_t": np.linspace(0.0, 2.0, 21),
                   "overshoot": 0.1, "settling_time": 1.5, "band": 0.02, "step_samples": None,
                   "band_omega": None, "label": "loop"},
          aliases={"dense_omega": ("frequenc",), "step_t": ("t",)}, allowed=MIMO),
    Entry("design_check.step_rows", dcheck.step_rows,
          lambda: {"loop": 1, "step": _step_table(), "settling_time": 0.5,
                   "overshoot": 0.1, "band": 0.02, "label": "loop"}),
    Entry("arm.nonlinear.nonlinear_run", nonlinear.nonlinear_run,
          lambda: {"design": _design2(), "arm": arm(), "path": _cl_path(), "gain_scale": 1.0,
                   "plant": None}, allowed=DOMAIN),
    Entry("arm.nonlinear.nonlinear_runs", nonlinear.nonlinear_runs,
          lambda: {"designs": {"d": _design2()}, "arm": arm(), "paths_": [_cl_path()],
                   "param_scales": (1.0,), "gain_scales": (1.0,), "cases": None,
                   "keep_frames": False, "scaled": ("m1", "m2")},
          aliases={"paths_": ("path",)}, allowed=DOMAIN),
    Entry("arm.nonlinear.monte_carlo", nonlinear.monte_carlo,
          lambda: {"design": _design2(), "n": 1, "spread": 0.1, "seed": 0, "n_jobs": 1,
                   "arm": arm(), "paths_": [_cl_path()], "params": ("m1",), "backend": None,
                   "box": None, "corners": False},
          # n_jobs not fuzzed: -1 (a valid value) starts a process per core
          aliases={"paths_": ("path",)}, allowed=DOMAIN, skip=("n_jobs",)),
    Entry("arm.nonlinear.campaign", nonlinear.campaign,
          lambda: {"designs": {"d": _design2()}, "n": 1, "seed": 0, "n_jobs": 1,
                   "backend": None, "box": {"m1": (0.9, 1.1)}, "paths_": [_cl_path()]},
          # n not fuzzed here: campaign passes it to monte_carlo, whose n is fuzzed above;
          # a valid large n (a hypothesis array of 4194) ran 8388 closed loops, 46 s of CI
          aliases={"paths_": ("path",)}, allowed=DOMAIN, skip=("n_jobs", "n")),
    Entry("arm.nonlinear.design_record", nonlinear.design_record,
          lambda: {"design": _design2()}),
    Entry("arm.nonlinear.random_arms", nonlinear.random_arms,
          lambda: {"n": 3, "seed": 1, "box": {"m1": (0.5, 1.5)}}),
    Entry("arm.nonlinear.corner_arms", nonlinear.corner_arms,
          lambda: {"box": {"m1": (0.5, 1.5), "l2": (0.8, 1.2)}, "start": 2}),
    Entry("arm.nonlinear.campaign_summary", nonlinear.campaign_summary,
          lambda: {"table": _mc_table(), "targets": {"ellipse": 1e-3},
                   "quantiles": (0.5, 0.9)}),
    Entry("arm.nonlinear.convergence", nonlinear.convergence,
          lambda: {"table": _mc_table(), "column": "worst_ferr", "targets": None,
                   "ns": [1, 2]}),
    Entry("plotting.plot_campaign_cdfs", plotting.plot_campaign_cdfs,
          lambda: {"table": _mc_table(), "targets": {"ellipse": 1e-3}, "axes": None}),
    Entry("plotting.plot_campaign_convergence", plotting.plot_campaign_convergence,
          lambda: {"conv": nonlinear.convergence(_mc_table()), "axes": None}),
    Entry("arm.validation.minimal_loop_matrices", validation.minimal_loop_matrices,
          lambda: {"model": mimo_model(), "rtol": 1e-4}),
    Entry("arm.validation.pd_loop_poles", validation.pd_loop_poles,
          lambda: {"model": mimo_model(), "kp": _pd()[0], "kd": _pd()[1], "rtol": 1e-4}),
]


#: Modules whose whole ``__all__`` must be in the table (or exempt below, with the reason).
MODULES = ["plant", "templates", "specs", "bounds", "io", "paper", "plotting.nichols",
           "plotting.timeplots", "plotting.style", "controllers", "structures", "mimo", "design",
           "prefilter", "step_choice", "document", "design_check", "verify", "interactive", "analysis", "arm.robot", "arm.simulate", "arm.paths", "arm.records", "arm.identify",
           "arm.linearize", "arm.validation", "arm.nonlinear", "arm.laws"]
EXEMPT = {
    "specs.Spec": "abstract base; its methods are fuzzed through the concrete specs",
    "specs.OutputDisturbance": "an alias of Sensitivity",
    "bounds.InfeasibleSpecError": "an exception class",
    "bounds.Bounds": "built by compute_bounds; its methods are in the table",
    "bounds.BoundSource": "a plain record kept by Bounds.source (built by compute_bounds)",
    "bounds.InterpolatedMarginWarning": "a warning class",
    "bounds.EVALUATION_BUDGET": "a constant (the bound engine's evaluation budget)",
    "plant.PointBudgetWarning": "a warning class",
    "plant.POINT_BUDGET": "a constant (the sampling budget)",
    "plant.MAX_SAMPLES": "a constant (the largest sampling)",
    "plant.DEFAULT_TOL_DB": "a constant (the default outline tolerance)",
    "plant.DEFAULT_TOL_DEG": "a constant (the default outline tolerance)",
    "plant.FULL_GRID_PARAMETERS": "a constant (the default sampling's rule)",
    "templates.Template": "a plain record returned by TemplateSet[i]",
    "arm.simulate.SimulationError": "an exception class",
    "arm.simulate.zero_torque": "ignores its arguments by design (tau = 0)",
    "arm.paths.IDENTIFICATION_MOTIONS": "a constant",
    "arm.paths.VALIDATION_MOTION": "a constant",
    "io.REPO_ROOT": "a constant",
    "io.SIGNIFICANT_DIGITS": "a constant",
    "arm.linearize.MAX_MODE_GROWTH": "a constant",
    "io.DATA_DIR": "a constant",
    "io.FIGURES_DIR": "a constant",
    "paper.Paper": "built by paper.load",
    "paper.PID": "re-exported from qftlab.controllers (covered with that module)",
    "plotting.nichols.FrequencyLabels": "an artist; used through frequency_labels",
    "plotting.nichols.SPEC_STYLE": "a constant (the line style of each spec's bounds)",
    "plotting.style.HOUSE_STYLE": "a constant",
    "plotting.style.DPI": "a constant",
    "plotting.style.use_style": "takes no arguments",
    "mimo.SingularPlantError": "an exception class",
    "mimo.MAX_CORNERS": "a constant",
    "mimo.StabilityResult": "a plain record returned by robustly_stable",
    "design.InfeasibleDesignError": "an exception class",
    "design.PIDDesign": "a plain record returned by optimal_pid (its from_controller is in "
                        "the table)",
    "design.Design": "a plain record returned by optimal_controller",
    "design.MARGIN_DB": "a constant",
    "prefilter.MAX_PREFILTER_ORDER": "a constant",
    "design.SEARCH_MEMBERS": "a constant",
    "verify.Verification": "a plain record returned by verify_design",
    "verify.POLE_MARGIN": "a constant",
    "verify.VERIFY_DENSITY": "a constant",
    "structures.ZETA_ANY": "a constant",
    "structures.ZETA_COMPLEX": "a constant",
    "prefilter.PrefilterDesign": "a plain record returned by design_prefilter",
    "step_choice.StepChoice": "a plain record returned by choose_by_steps",
    "design_check.CHECK_COLUMNS": "a constant",
    "design_check.MET_RTOL": "a constant",
    "controllers.Controller": "made by as_controller (in the table, with its tf method)",
    "interactive.LoopShaper": "builds ipywidgets and a figure per call (checks in its "
                              "constructor; tests/test_interactive.py drives it)",
    "interactive.loop_shaper": "builds a LoopShaper (see above)",
    "interactive.POLE_MARGIN": "a constant",
    "interactive.SaveCheck": "a plain record returned by check_for_save",
    "arm.records.MIN_SAMPLES": "a constant",
    "arm.records.simpson_weights": "a quadrature kernel (n and h come from records checked by "
                                   "its callers)",
    "arm.identify.ELEMENTS": "a constant",
    "arm.validation.POLE_MERGE_RTOL": "a constant",
}

ALLOWED = (TypeError, ValueError)

# ---------------------------------------------------------------------- wrong values


def _garbage(*a, **k):
    return "garbage"


def _wrong_length(*a, **k):
    return np.ones(7)


def _nan_out(*a, **k):
    return np.full(2, np.nan)


def _pool():
    return [
        None, "abc", "", b"xy", True, 1j, object(), {"x": 1}, (), [], set(),
        np.nan, np.inf, -np.inf, -1.0, 0.0, 2.5, -3, 0, 10**12, 1e308, 5e-324,
        [np.nan], [np.inf, 1.0], [1.0, -1.0], [[1.0, 2.0], [3.0]], ["a", "b"],
        np.array([]), np.zeros((0, 2)), np.full((2, 3), np.nan), np.ones((3, 3, 3)),
        np.array([1.0, np.nan]), np.array([1 + 1j, 2.0]), np.array(["a", "b"]),
        _garbage, _wrong_length, _nan_out,
    ]


def _names(entry: Entry, arg: str) -> tuple[str, ...]:
    return (arg, *entry.aliases.get(arg, ()))


def _run(entry: Entry, arg: str, value) -> None:
    kw = dict(entry.good())
    kw[arg] = value
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            entry.call(**kw)
    except DOMAIN + entry.allowed:
        return
    except ALLOWED as exc:
        msg = str(exc).lower()
        names = _names(entry, arg)
        assert any(n.lower() in msg for n in names), (
            f"{entry.target}({arg}={value!r}) raised {type(exc).__name__} without naming "
            f"{names}: {exc}"
        )
    except Exception as exc:  # anything else is a bug: an unchecked argument
        raise AssertionError(
            f"{entry.target}({arg}={value!r}) raised {type(exc).__name__}: {exc}"
        ) from exc
    finally:
        if entry.target.startswith("plotting."):  # figures made for ax=None
            keep = axes().figure.number
            for num in plt.get_fignums():
                if num != keep:
                    plt.close(num)


CASES = [(e, a) for e in ENTRIES for a in e.args]
IDS = [f"{e.target}:{a}" for e, a in CASES]


def test_valid_calls_pass():
    """The table's valid arguments are valid (else every fuzz case would test nothing)."""
    for e in ENTRIES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            e.call(**e.good())


@pytest.mark.parametrize(("entry", "arg"), CASES, ids=IDS)
def test_wrong_values_are_named(entry, arg):
    """Every value of the fixed pool, in place of each argument in turn."""
    for value in _pool():
        _run(entry, arg, value)


#: hypothesis arrays per argument (the fixed pool already holds the common wrong values;
#: 8 keeps the whole fuzz near 20 s of CPU with ~1100 cases)
N_ARRAYS = 8
ARRAYS = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.complex128, np.int64, np.bool_]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3),
    elements=None,
)


@pytest.mark.parametrize(("entry", "arg"), CASES, ids=IDS)
@settings(max_examples=N_ARRAYS, derandomize=True, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(value=ARRAYS)
def test_random_arrays_are_named(entry, arg, value):
    """hypothesis arrays (any dtype, 0-3 dimensions, sides 0-3, NaN/inf included)."""
    _run(entry, arg, value)


def _exports(module: str) -> list[str]:
    return list(importlib.import_module(f"qftlab.{module}").__all__)


def _covered_name(target: str) -> str:
    """``module.Name`` of an entry's target (``module`` one of MODULES, e.g. ``arm.robot``)."""
    for m in sorted(MODULES, key=len, reverse=True):
        if target.startswith(m + "."):
            return f"{m}.{target[len(m) + 1:].split('.')[0]}"
    return ".".join(target.split(".")[:2])


def test_every_public_name_is_in_the_table():
    """Each ``__all__`` name of the covered modules has an entry or a stated exemption."""
    covered = {_covered_name(e.target) for e in ENTRIES}
    for sub in ("nichols", "timeplots", "style"):
        covered |= {f"plotting.{sub}.{e.target.split('.')[1]}" for e in ENTRIES
                    if e.target.startswith("plotting.")}
    missing = [f"{m}.{n}" for m in MODULES for n in _exports(m)
               if f"{m}.{n}" not in covered and f"{m}.{n}" not in EXEMPT]
    assert not missing, f"public names without a fuzz entry: {missing}"
    n_args = len(CASES)
    print(f"\nAPI fuzz: {len(ENTRIES)} entry points, {n_args} arguments, "
          f"{len(_pool())} pool values + {N_ARRAYS} hypothesis arrays each")


EXEMPT.update(EXEMPT_CLOSED_LOOP)

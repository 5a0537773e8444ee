"""The paper's worked case: the two-link robot arm, on top of the QFT engine.

* :mod:`~qftlab.arm.robot` — the arm's dynamics (eq. 4–8), kinematics and eq. 6 as printed;
* :mod:`~qftlab.arm.paths` — joint motions for the identification, Cartesian test paths;
* :mod:`~qftlab.arm.simulate` — the open-loop arm and the nonlinear closed loop (prefilter,
  PID, arm) with the metrics of a run;
* :mod:`~qftlab.arm.records` — a sampled record's check, its finite Fourier transforms and
  the default fitting band;
* :mod:`~qftlab.arm.identify` — frequency-domain fits of ``a/(s(s+b))`` elements (SISO and
  2 × 2) from records;
* :mod:`~qftlab.arm.linearize` — the arm's records, a fit per motion, the interval family;
* :mod:`~qftlab.arm.validation` — the fitted models in closed loop under PD control;
* :mod:`~qftlab.arm.nonlinear` — a QFT design on the nonlinear arm: paths, model errors,
  Monte Carlo.

The arm uses the engine (:mod:`qftlab.controllers` for its PIDs and prefilters); nothing in
the engine imports the arm. Import the modules themselves, e.g.
``from qftlab.arm import robot``.
"""

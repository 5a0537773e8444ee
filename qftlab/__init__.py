"""qftlab: Quantitative Feedback Theory toolkit and robot-arm workbook.

The generic QFT engine serves any uncertain plant and any specifications: ``plant`` (the one
uncertain-plant type, :class:`~qftlab.plant.ParametricPlant`), ``templates``, ``specs``,
``bounds``, ``controllers``, ``structures``, ``mimo``, ``analysis``, ``design`` (the
optimiser), ``prefilter``, ``step_choice``, ``document`` (``design.json``) and
``design_check``. The paper's worked case, the two-link arm, is the subpackage
``qftlab.arm``; ``paper`` holds the published numbers. The faces sit on top: ``plotting``
draws, ``interactive`` is the loop shaper, ``app`` serves it; ``workbook`` executes the
numbered notebooks. Imports point one way (``tests/test_architecture.py`` keeps it so): the
engine imports neither the arm, nor the paper, nor a face.
"""

__version__ = "0.1.0"

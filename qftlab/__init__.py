"""qftlab: Quantitative Feedback Theory toolkit and robot-arm workbook.

The QFT engine (``plant``, ``templates``, ``specs``, ``bounds``) serves any uncertain plant;
the arm (``robot``, ``paths``, ``simulate``) needs no QFT; ``plotting`` draws; ``workbook``
executes the numbered notebooks.
"""

__version__ = "0.1.0"

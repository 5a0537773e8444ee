"""Drawing: the house style, the one figure writer ``save`` and the workbook's plots.

Compute lives elsewhere; every function here takes data, draws it on ``ax`` (a new figure
when ``ax`` is None), and returns the figure objects. Nothing here calls ``plt.show()``.
"""

from .analysis import *  # noqa: F401,F403
from .analysis_plots import *  # noqa: F401,F403
from .identification import *  # noqa: F401,F403
from .nichols import *  # noqa: F401,F403
from .style import *  # noqa: F401,F403
from .timeplots import *  # noqa: F401,F403

"""hrc-ompl: proactive human-robot collision avoidance for a UR16e.

Importing the top-level package is cheap: it pulls in no OMPL, SAPIEN, torch
or Rerun. Import the subpackage you need (``hrc_ompl.robot``,
``hrc_ompl.risk``, ``hrc_ompl.planners``, ...).
"""

import logging

from hrc_ompl.errors import HrcOmplError

__all__ = ["HrcOmplError", "__version__"]
__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

"""Online replanning against moving obstacles (see :mod:`casplan.online.replanner`).

:class:`Replanner` keeps a problem's compiled Functions, FCL objects and QP setup alive and
steps its SQP every control tick; :mod:`casplan.online.scenes` is tesseract's online-planning
benchmark (gantry + IRB2400 + a human) and :mod:`casplan.online.workcell` a workcell of
casplan's own (an example-robot-data arm on a 2-axis gantry).
"""

from casplan.online.replanner import Replanner
from casplan.online.settings import OnlineInputError, OnlineSettings, Tick

__all__ = ["OnlineInputError", "OnlineSettings", "Replanner", "Tick"]

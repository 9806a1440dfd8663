"""Rerun logging of runs (the only subpackage that imports ``rerun``).

>>> from hrc_ompl.viz import RunRecorder, read_recording  # doctest: +SKIP
>>> with RunRecorder("runs/demo/run.rrd") as rec:  # doctest: +SKIP
...     rec.log_event("replan", "U=31.2 > tau=20", t=1.3)
>>> read_recording("runs/demo/run.rrd").count_events("replan")  # doctest: +SKIP
1
"""

from hrc_ompl.viz.recorder import (
    APF,
    EVENTS,
    FORECAST,
    HUMAN,
    HUMAN_OBSERVED,
    HUMAN_TRUTH,
    NOMINAL_TOOL_PATH,
    REPLANNED_TOOL_PATH,
    ROBOT_CAPSULES,
    STATE,
    TAU,
    TIMELINE,
    TREE,
    RecordingSummary,
    RunRecorder,
    add_viz_arguments,
    read_recording,
    recorder_from_args,
)

__all__ = [
    "APF",
    "EVENTS",
    "FORECAST",
    "HUMAN",
    "HUMAN_OBSERVED",
    "HUMAN_TRUTH",
    "NOMINAL_TOOL_PATH",
    "REPLANNED_TOOL_PATH",
    "ROBOT_CAPSULES",
    "STATE",
    "TAU",
    "TIMELINE",
    "TREE",
    "RecordingSummary",
    "RunRecorder",
    "add_viz_arguments",
    "read_recording",
    "recorder_from_args",
]

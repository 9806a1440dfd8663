"""Closed-loop execution: the 10 Hz monitor, simulated perception and faults, trials, metrics.

>>> from hrc_ompl.execution import run_trial, walk_by_trial
>>> result = run_trial(walk_by_trial(), seed=0)     # SAPIEN twin, A-RRT*, shipped forecaster
>>> result.contact, result.min_clearance_m, result.replans

Pieces, bottom up: :mod:`.config` (settings and method switches),
:mod:`.events` (states and logs), :mod:`.observations` (frames and history),
:mod:`.monitor` (the state machine and the discrete-event latency model),
:mod:`.sensing` (person track, perception, faults), :mod:`.plant` (what the
loop drives), :mod:`.loop`, :mod:`.metrics`, :mod:`.methods` (the compared
methods as configuration), :mod:`.trial` (a full trial on the twin),
and :mod:`.ssm` (ISO/TS 15066 separation math).
"""

from hrc_ompl.execution.config import LatencyModel, MonitorConfig, RetryPolicy
from hrc_ompl.execution.events import (
    Cause,
    FaultRecord,
    MonitorState,
    ReplanRecord,
    TickRecord,
    Transition,
)
from hrc_ompl.execution.loop import LoopLog, run_loop
from hrc_ompl.execution.methods import METHODS, method_config
from hrc_ompl.execution.metrics import TrialResult, TrialSeries, trial_metrics
from hrc_ompl.execution.monitor import (
    ExecutionMonitor,
    Motion,
    PrefixScore,
    Segment,
    SsmReading,
    time_scaled,
)
from hrc_ompl.execution.observations import Observation, ObservationBuffer
from hrc_ompl.execution.plant import GroundTruth, KinematicPlant, Plant
from hrc_ompl.execution.sensing import (
    FAULT_TYPES,
    CorruptJoints,
    Dropout,
    Fault,
    FrozenStream,
    JointJump,
    LatencySpike,
    OutOfOrder,
    PerceptionConfig,
    PerceptionStream,
    PersonTrack,
    PlannerTimeout,
    fault_from_dict,
)
from hrc_ompl.execution.trial import (
    TaskSpec,
    TrialConfig,
    run_trial,
    standing_trial,
    walk_by_trial,
)

__all__ = [
    "FAULT_TYPES",
    "METHODS",
    "Cause",
    "CorruptJoints",
    "Dropout",
    "ExecutionMonitor",
    "Fault",
    "FaultRecord",
    "FrozenStream",
    "GroundTruth",
    "JointJump",
    "KinematicPlant",
    "LatencyModel",
    "LatencySpike",
    "LoopLog",
    "MonitorConfig",
    "MonitorState",
    "Motion",
    "PrefixScore",
    "Observation",
    "ObservationBuffer",
    "OutOfOrder",
    "PerceptionConfig",
    "PerceptionStream",
    "PersonTrack",
    "Plant",
    "PlannerTimeout",
    "ReplanRecord",
    "RetryPolicy",
    "Segment",
    "SsmReading",
    "TaskSpec",
    "TickRecord",
    "TrialConfig",
    "TrialResult",
    "TrialSeries",
    "Transition",
    "fault_from_dict",
    "method_config",
    "run_loop",
    "run_trial",
    "standing_trial",
    "time_scaled",
    "trial_metrics",
    "walk_by_trial",
]

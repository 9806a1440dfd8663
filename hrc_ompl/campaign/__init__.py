"""The evaluation campaign: scenarios as data, compared methods, faults, runner, report.

>>> from hrc_ompl.campaign import builtin_scenarios, TrialSpec, run_campaign, write_report
>>> s = builtin_scenarios()["S2"]
>>> run_campaign([TrialSpec(s, "ours", seed) for seed in range(3)], "runs/c")  # doctest: +SKIP
>>> write_report("runs/c")                                                      # doctest: +SKIP

Pieces: :mod:`.params` (random fields), :mod:`.scenarios` (ScenarioSpec, the
TOML/JSON file format, S1-S4), :mod:`.methods` (the compared methods as
MonitorConfig switches), :mod:`.faults` (fault sets anchored on the
person's closest approach), :mod:`.runner` (trials, resumable CSV, local
processes or Ray) and :mod:`.report` (summary.json, report.md, figures).
The command is ``hrc-ompl scenarios`` (:mod:`hrc_ompl.cli.scenarios`).
"""

from hrc_ompl.campaign.faults import FAULT_SETS, Phantom, PhantomInjector, make_faults
from hrc_ompl.campaign.methods import METHOD_LABELS, METHOD_ORDER, build_configs, parse_methods
from hrc_ompl.campaign.params import Choice, Uniform
from hrc_ompl.campaign.report import SUMMARY_KEYS, load_rows, summarize, write_report
from hrc_ompl.campaign.runner import (
    CampaignStore,
    TrialSpec,
    execute_trial,
    outcome_metrics,
    run_campaign,
)
from hrc_ompl.campaign.scenarios import (
    MOTION_KINDS,
    BvhMotion,
    CameraSpec,
    OccluderSpec,
    PerceptionSpec,
    ReachMotion,
    ScenarioInstance,
    ScenarioSpec,
    ScriptMotion,
    ScriptStep,
    StandMotion,
    WalkByMotion,
    builtin_scenarios,
    dump_scenario,
    load_scenario,
    resolve_scenarios,
    scenario_from_dict,
    scenario_to_dict,
)

__all__ = [
    "FAULT_SETS",
    "METHOD_LABELS",
    "METHOD_ORDER",
    "MOTION_KINDS",
    "SUMMARY_KEYS",
    "BvhMotion",
    "CameraSpec",
    "CampaignStore",
    "Choice",
    "OccluderSpec",
    "PerceptionSpec",
    "Phantom",
    "PhantomInjector",
    "ReachMotion",
    "ScenarioInstance",
    "ScenarioSpec",
    "ScriptMotion",
    "ScriptStep",
    "StandMotion",
    "TrialSpec",
    "Uniform",
    "WalkByMotion",
    "build_configs",
    "builtin_scenarios",
    "dump_scenario",
    "execute_trial",
    "load_rows",
    "load_scenario",
    "make_faults",
    "outcome_metrics",
    "parse_methods",
    "resolve_scenarios",
    "run_campaign",
    "scenario_from_dict",
    "scenario_to_dict",
    "summarize",
    "write_report",
]

"""The compared methods of a campaign: configuration of the one closed loop, never forks.

Each method is a set of :class:`~hrc_ompl.execution.config.MonitorConfig`
switches defined in :data:`hrc_ompl.execution.methods.METHODS`; this module
adds the campaign's order, labels and the settings every method shares
(τ, d_th, the latency model).
"""

from __future__ import annotations

from typing import Any

from hrc_ompl.errors import InputError

__all__ = ["METHOD_LABELS", "METHOD_ORDER", "build_configs", "parse_methods"]

#: Report order: ours first, then the baselines.
METHOD_ORDER: tuple[str, ...] = (
    "ours",
    "constant_velocity",
    "no_prediction",
    "static_person",
    "rrtconnect",
    "ssm",
)

#: What each method is, for tables.
METHOD_LABELS: dict[str, str] = {
    "ours": "CNN-BiLSTM + APF + A-RRT*",
    "constant_velocity": "constant velocity + APF + A-RRT*",
    "no_prediction": "no prediction (current pose) + APF + A-RRT*",
    "static_person": "static person (plan once, no rescoring)",
    "rrtconnect": "CNN-BiLSTM + APF + RRTConnect",
    "ssm": "plain SSM (ISO/TS 15066 stop/slow, no replanning)",
    "ours_ssm": "ours + enforced SSM layer",
    "ours_spread": "ours, capsules inflated by the forecast spread",
}


def parse_methods(text: str | list[str] | None) -> list[str]:
    """``"all"`` / ``"ours,ssm"`` / a list -> validated method names (in the given order)."""
    from hrc_ompl.execution.methods import METHODS

    items = ["ours"] if text is None else (text.split(",") if isinstance(text, str) else text)
    items = [s.strip() for s in items if s.strip()]
    if items == ["all"]:
        return [m for m in METHOD_ORDER if m in METHODS]
    bad = [m for m in items if m not in METHODS]
    if bad:
        raise InputError(f"unknown method(s) {bad}; choose from {', '.join(METHODS)} or all")
    return list(dict.fromkeys(items))


def build_configs(
    method: str, *, tau: float, d_th_m: float, latency: str = "measured", **monitor: Any
) -> tuple[Any, Any]:
    """``(MonitorConfig, RiskConfig)`` of ``method`` with the campaign's τ, d_th and latency.

    τ goes to both the monitor's trigger and the risk field (so the
    planner's validity threshold is the same τ); ``monitor`` are further
    :class:`~hrc_ompl.execution.config.MonitorConfig` overrides.
    """
    from hrc_ompl.execution.config import LatencyModel
    from hrc_ompl.execution.methods import method_config
    from hrc_ompl.risk import RiskConfig

    mcfg = method_config(method, tau=float(tau), latency=LatencyModel(mode=latency), **monitor)
    return mcfg, RiskConfig(tau=float(tau), d_th_m=float(d_th_m))

"""Log a finished trial to a Rerun recording (through :mod:`hrc_ompl.viz`, never ``rerun`` here).

Logged after the run, from the monitor's logs and the loop's per-step
record, so nothing is logged from inside the control loop. Per tick: the
robot's capsules, the observed person and the 1 s forecast, the true
person's capsules, the APF score with τ, the clearance, the SSM margin and
the monitor's state. Events (``monitor/events``): ``hold``, ``replan``
(one per planner call), ``commit``, ``resume``, ``rejoin``, ``fault``,
``done``. Plans: the nominal tool path and every committed tool path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hrc_ompl.execution.events import Cause, MonitorState
from hrc_ompl.execution.loop import LoopLog

__all__ = ["log_trial", "tool_path"]


def tool_path(robot: Any, path: np.ndarray, step_rad: float = 0.05) -> np.ndarray:
    """Tool positions ``(M, 3)`` along a joint path ``(N, 6)`` interpolated every ``step_rad``."""
    path = np.asarray(path, dtype=np.float64)
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step_rad)))
        pts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    q = np.concatenate(pts)
    return robot.tool_pose(q)[:, :3, 3]


def _event_kind(tr) -> str | None:
    if tr.cause is Cause.START:
        return None
    if tr.dst is MonitorState.REPLAN:
        return "replan"
    if tr.dst is MonitorState.HOLD:
        return "hold"
    if tr.cause is Cause.PLAN_COMMITTED:
        return "commit"
    if tr.cause is Cause.REJOIN_NOMINAL:
        return "rejoin"
    if tr.cause in (Cause.RISK_CLEARED, Cause.SSM_CLEARED):
        return "resume"
    if tr.dst is MonitorState.DONE:
        return "done"
    if tr.cause is Cause.SEGMENT_DONE:
        return "segment"
    return None


def log_trial(
    recorder: Any,
    monitor: Any,
    log: LoopLog,
    *,
    robot: Any,
    workcell: Any = None,
    segments: Any = (),
    human: Any = None,
) -> None:
    """Write one trial to ``recorder`` (a :class:`hrc_ompl.viz.RunRecorder`)."""
    if workcell is not None:
        for box in workcell.obstacles():
            if box.name == "floor":
                continue
            recorder.log_workcell_box(box.name, box.center, box.size)
    if segments:
        nominal = np.concatenate([seg.nominal.sample_uniform(0.05)[1] for seg in segments])
        recorder.log_nominal_tool_path(robot.tool_pose(nominal)[:, :3, 3], t=0.0)
    tau = monitor.config.tau
    frames = {round(f[0], 6): f for f in monitor.frames}
    step_of = {round(float(t), 6): i for i, t in enumerate(log.t_s)}
    for tk in monitor.ticks:
        t = float(tk.t_s)
        recorder.set_time(t)
        i = step_of.get(round(t, 6))
        if i is not None:
            q = log.q[i]
            recorder.log_robot_capsules(robot.capsules(q)[0], robot.capsule_radii)
            if np.isfinite(log.clearance_m[i]):
                recorder.log_scalar("clearance_m", float(log.clearance_m[i]))
            if human is not None and log.person is not None and np.all(np.isfinite(log.person[i])):
                segs, radii = human.capsules(log.person[i])
                recorder.log_human_truth(segs, radii)
        fr = frames.get(round(t, 6))
        if fr is not None:
            _, pose, mask, poses = fr
            if pose is not None:
                recorder.log_human(pose, mask=mask)
            if poses is not None:
                recorder.log_forecast(poses[1:])
        if not math.isnan(tk.risk):
            recorder.log_apf(tk.risk, tau=tau if tau is not None else 20.0)
        if np.isfinite(tk.ssm_margin_m):
            recorder.log_scalar("ssm_margin_m", tk.ssm_margin_m)
        recorder.log_state(tk.state.value)
    for tr in monitor.transitions:
        kind = _event_kind(tr)
        if kind is not None:
            recorder.log_event(kind, f"{tr.cause.value}: {tr.detail}".rstrip(": "), t=tr.t_s)
    for f in monitor.faults:
        if f.active:
            recorder.log_event("fault", f"{f.cause.value}: {f.detail}", t=f.t_s)
    for t, path, _kind in monitor.committed_paths:
        recorder.log_replanned_tool_path(tool_path(robot, path), t=t)
    for t, edges in getattr(monitor, "plan_trees", []):
        if len(edges):
            e = np.asarray(edges, dtype=np.float64)
            tp = robot.tool_pose(e.reshape(-1, 6))[:, :3, 3].reshape(-1, 2, 3)
            recorder.log_tree(tp, t=t)

"""One Rerun recording per run: the person, the forecast, the arm, plans and monitor events.

This is the only module of the package that imports ``rerun`` (0.41), so an
SDK change touches one file. :class:`RunRecorder` writes an ``.rrd`` file
with ``RecordingStream.save`` (no viewer needed) and can also stream to a
spawned viewer (``spawn=True``, the CLI's ``--spawn``).

Entity tree (all in metres, world frame Z up, on the ``sim_time`` timeline
of simulated seconds):

==============================  ================================================
``world/robot/capsules``        the arm's link capsules (Capsules3D)
``world/human/observed``        the person now: joints (Points3D) + bones (LineStrips3D)
``world/human/forecast/<k>``    forecast step ``k`` = 1..H, colour fading with k
``world/human/truth``           optional ground-truth person capsules (twin)
``world/workcell/...``          static boxes (table, task object), logged once
``plan/nominal_tool_path``      the nominal tool path (LineStrips3D)
``plan/replanned_tool_path``    the latest replanned tool path
``plan/tree``                   A-RRT* tree edges as tool-position segments
``metrics/apf``                 APF risk score U (Scalars) and ``metrics/tau`` τ
``metrics/<name>``              any other scalar (clearance, SSM margin, ...)
``monitor/state``               the monitor's state (TextLog)
``monitor/events``              replans, holds, faults (TextLog, ``"<kind>: <text>"``)
==============================  ================================================

Static context (the skeleton's keypoint names and connections as an
AnnotationContext on ``world/human``, the workcell) is logged once. Never
call the recorder from inside an algorithm's inner loop: log results.
"""

from __future__ import annotations

import argparse
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array
from hrc_ompl.errors import InputError
from hrc_ompl.human import BONES, JOINTS, N_JOINTS, check_skeleton

logger = logging.getLogger(__name__)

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

TIMELINE = "sim_time"
ROBOT_CAPSULES = "world/robot/capsules"
HUMAN = "world/human"
HUMAN_OBSERVED = "world/human/observed"
HUMAN_TRUTH = "world/human/truth"
FORECAST = "world/human/forecast"
WORKCELL = "world/workcell"
NOMINAL_TOOL_PATH = "plan/nominal_tool_path"
REPLANNED_TOOL_PATH = "plan/replanned_tool_path"
TREE = "plan/tree"
APF = "metrics/apf"
TAU = "metrics/tau"
STATE = "monitor/state"
EVENTS = "monitor/events"

_ROBOT_RGB = (90, 140, 230)
_HUMAN_RGB = (240, 150, 40)
_FORECAST_RGB = (220, 60, 200)
_NOMINAL_RGB = (120, 120, 120)
_REPLAN_RGB = (40, 200, 80)
_TREE_RGB = (150, 200, 150)
_TAU_RGB = (230, 40, 40)
_EVENT_LEVELS = {"replan": "INFO", "hold": "WARN", "fault": "ERROR", "resume": "INFO"}


def _quat_z_to(direction: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternions ``(N, 4)`` (x, y, z, w) rotating +Z onto each unit ``direction (N, 3)``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    w = 1.0 + direction @ z
    quat = np.concatenate([axis, w[:, None]], axis=1)
    opposite = w < 1e-9
    quat[opposite] = (1.0, 0.0, 0.0, 0.0)  # 180° about x
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


def _capsules(segments: ArrayLike, radii: ArrayLike, rgb, alpha: int = 255) -> rr.Capsules3D:
    seg = as_float_array(segments, "segments", shape_tail=(2, 3), finite=False)
    seg = seg.reshape(-1, 2, 3)
    r = np.broadcast_to(as_float_array(radii, "radii", finite=False).ravel(), (len(seg),))
    ok = np.all(np.isfinite(seg), axis=(1, 2)) & np.isfinite(r)
    seg, r = seg[ok], r[ok]
    axis = seg[:, 1] - seg[:, 0]
    length = np.linalg.norm(axis, axis=1)
    direction = np.where(
        length[:, None] > 1e-12, axis / np.maximum(length, 1e-12)[:, None], [0.0, 0.0, 1.0]
    )
    return rr.Capsules3D(
        lengths=length,
        radii=r,
        translations=seg[:, 0],
        quaternions=_quat_z_to(direction),
        colors=[(*rgb, alpha)],
    )


class RunRecorder:
    """Writes one ``.rrd`` recording of a run (and optionally streams it to a viewer).

    Parameters
    ----------
    path : str or Path or None
        Output ``.rrd`` file (parent folders are created). ``None`` with
        ``spawn=True`` streams to the viewer only.
    application_id : str
        Rerun application id (groups recordings in the viewer).
    recording_id : str, optional
        Fixed recording id (default: a random one from Rerun).
    spawn : bool
        Also start a Rerun viewer and stream to it. If no viewer can be
        started (no display, no binary) a warning is logged and the file is
        still written.

    Use as a context manager, or call :meth:`close` to flush the file.
    Every ``log_*`` method takes an optional ``t`` (simulated seconds) that
    sets the time first; otherwise the last :meth:`set_time` applies.
    """

    def __init__(
        self,
        path: str | Path | None,
        *,
        application_id: str = "hrc-ompl",
        recording_id: str | None = None,
        spawn: bool = False,
    ) -> None:
        if path is None and not spawn:
            raise InputError("RunRecorder needs a path, spawn=True, or both")
        self.path = Path(path) if path is not None else None
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        rr.set_log_time_enabled(False, recording=self._rec)  # sim_time is the only clock
        sinks = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if spawn:
            try:
                self._rec.spawn(connect=False)
                sinks.append(rr.GrpcSink())
            except Exception as exc:  # no viewer binary or no display
                logger.warning("could not spawn a Rerun viewer (%s); writing the file only", exc)
        if not sinks:
            raise InputError("RunRecorder has nothing to write to (no path and no viewer)")
        self._rec.set_sinks(*sinks)
        self._closed = False
        self._time_s = 0.0
        self._n_forecast_entities = 0
        self._event_counts: Counter[str] = Counter()
        self._log_static_context()

    # -- lifecycle ---------------------------------------------------------
    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Flush and close the recording (idempotent)."""
        if self._closed:
            return
        self._rec.flush()
        self._rec.disconnect()
        self._closed = True

    @property
    def event_counts(self) -> dict[str, int]:
        """How many events of each kind were logged (``{"replan": 3, ...}``)."""
        return dict(self._event_counts)

    # -- time and static context ------------------------------------------
    def set_time(self, t_s: float) -> None:
        """Set the simulated time (s) for the following logs."""
        t = float(t_s)
        if not np.isfinite(t):
            raise InputError(f"t_s must be finite, got {t_s!r}")
        self._time_s = t
        self._rec.set_time(TIMELINE, duration=t)

    def _at(self, t: float | None) -> None:
        if t is not None:
            self.set_time(t)

    def _log(self, entity: str, *archetypes, static: bool = False) -> None:
        if self._closed:
            raise InputError("RunRecorder is closed")
        self._rec.log(entity, *archetypes, static=static)

    def _log_static_context(self) -> None:
        desc = rr.ClassDescription(
            info=rr.AnnotationInfo(id=0, label="person", color=_HUMAN_RGB),
            keypoint_annotations=[rr.AnnotationInfo(id=i, label=n) for i, n in enumerate(JOINTS)],
            keypoint_connections=[(int(a), int(b)) for a, b in BONES],
        )
        self._log(HUMAN, rr.AnnotationContext([desc]), static=True)
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log(TAU, rr.SeriesLines(colors=[_TAU_RGB], names="tau", widths=1.5), static=True)
        self._log(APF, rr.SeriesLines(names="APF U", widths=2.0), static=True)

    def log_workcell_box(self, name: str, center: ArrayLike, size: ArrayLike, rgb=(160, 130, 90)):
        """A static box ``world/workcell/<name>``: ``center (3,)`` and full ``size (3,)`` (m)."""
        c = as_float_array(center, "center", shape_tail=(3,)).reshape(3)
        s = as_float_array(size, "size", shape_tail=(3,)).reshape(3)
        self._log(
            f"{WORKCELL}/{name}",
            rr.Boxes3D(centers=[c], half_sizes=[s / 2], colors=[rgb]),
            static=True,
        )

    # -- world -------------------------------------------------------------
    def log_robot_capsules(
        self, segments: ArrayLike, radii: ArrayLike, *, t: float | None = None
    ) -> None:
        """The arm's capsules: ``segments (L, 2, 3)`` endpoints and ``radii (L,)`` (m)."""
        self._at(t)
        self._log(ROBOT_CAPSULES, _capsules(segments, radii, _ROBOT_RGB))

    def log_human_truth(
        self, segments: ArrayLike, radii: ArrayLike, *, t: float | None = None
    ) -> None:
        """Ground-truth person capsules ``(K, 2, 3)``/``(K,)`` (several people: ``(P*K, ...)``)."""
        self._at(t)
        self._log(HUMAN_TRUTH, _capsules(segments, radii, _HUMAN_RGB, alpha=90))

    def _skeleton(self, entity: str, skeleton, mask, rgb, alpha: int, radius: float) -> None:
        p = check_skeleton(skeleton, "skeleton")
        if p.ndim == 2:
            p = p[None]
        if p.ndim != 3:
            raise InputError(f"skeleton must be (15, 3) or (P, 15, 3), got {p.shape}")
        ok = np.all(np.isfinite(p), axis=-1)
        if mask is not None:
            m = np.asarray(mask, dtype=bool)
            if m.shape[-1:] != (N_JOINTS,):
                raise InputError(f"mask must have shape (..., {N_JOINTS}), got {m.shape}")
            ok &= np.broadcast_to(m, ok.shape)
        pts, ids = [], []
        strips = []
        for person, ok_p in zip(p, ok, strict=True):
            idx = np.nonzero(ok_p)[0]
            pts.append(person[idx])
            ids.append(idx)
            both = ok_p[BONES[:, 0]] & ok_p[BONES[:, 1]]
            strips.extend(person[BONES[both]])
        color = [(*rgb, alpha)]
        points = rr.Points3D(
            np.concatenate(pts) if pts else np.zeros((0, 3)),
            radii=radius,
            colors=color,
            class_ids=0,
            keypoint_ids=np.concatenate(ids) if ids else np.zeros(0, dtype=int),
        )
        lines = rr.LineStrips3D(strips if strips else [], radii=radius / 2, colors=color)
        self._log(entity, points, lines)

    def log_human(
        self,
        skeleton: ArrayLike,
        *,
        mask: ArrayLike | None = None,
        t: float | None = None,
    ) -> None:
        """The observed person: ``skeleton (15, 3)`` or ``(P, 15, 3)``; NaN/masked joints omitted.

        ``mask (15,)`` or ``(P, 15)``: True = observed.
        """
        self._at(t)
        self._skeleton(HUMAN_OBSERVED, skeleton, mask, _HUMAN_RGB, 255, 0.03)

    def log_forecast(self, forecast: ArrayLike, *, t: float | None = None) -> None:
        """Forecast ``(H, 15, 3)`` (steps 1..H, or ``(P, H, 15, 3)``): ``world/human/forecast/k``.

        Step k's colour fades with k. Entities of steps beyond this forecast's
        horizon (from an earlier, longer one) are cleared.
        """
        self._at(t)
        f = check_skeleton(forecast, "forecast")
        if f.ndim == 3:
            f = f[None]
        if f.ndim != 4:
            raise InputError(f"forecast must be (H, 15, 3) or (P, H, 15, 3), got {f.shape}")
        horizon = f.shape[1]
        for k in range(horizon):
            alpha = int(round(230 * (1.0 - k / (horizon + 1)) + 25))
            self._skeleton(f"{FORECAST}/{k + 1}", f[:, k], None, _FORECAST_RGB, alpha, 0.02)
        for k in range(horizon, self._n_forecast_entities):
            self._log(f"{FORECAST}/{k + 1}", rr.Clear(recursive=False))
        self._n_forecast_entities = max(self._n_forecast_entities, horizon)

    # -- plans -------------------------------------------------------------
    def _path(self, entity: str, points: ArrayLike, rgb, t: float | None) -> None:
        self._at(t)
        p = as_float_array(points, "points", shape_tail=(3,)).reshape(-1, 3)
        self._log(entity, rr.LineStrips3D([p], radii=0.006, colors=[rgb]))

    def log_nominal_tool_path(self, points: ArrayLike, *, t: float | None = None) -> None:
        """Nominal tool path: ``points (M, 3)`` (m)."""
        self._path(NOMINAL_TOOL_PATH, points, _NOMINAL_RGB, t)

    def log_replanned_tool_path(self, points: ArrayLike, *, t: float | None = None) -> None:
        """Latest replanned tool path: ``points (M, 3)`` (m)."""
        self._path(REPLANNED_TOOL_PATH, points, _REPLAN_RGB, t)

    def log_tree(self, edges: ArrayLike, *, t: float | None = None) -> None:
        """Planner tree edges as tool-position segments ``(E, 2, 3)`` (m)."""
        self._at(t)
        e = as_float_array(edges, "edges", shape_tail=(2, 3)).reshape(-1, 2, 3)
        self._log(TREE, rr.LineStrips3D(e, radii=0.002, colors=[_TREE_RGB]))

    # -- metrics and monitor -------------------------------------------------
    def log_apf(self, value: float, *, tau: float | None = None, t: float | None = None) -> None:
        """The APF risk score U (``metrics/apf``) and, if given, the threshold τ (``metrics/tau``).

        An infinite U (person unknown) is logged as NaN, which Rerun shows as a gap.
        """
        self._at(t)
        u = float(value)
        self._log(APF, rr.Scalars(u if np.isfinite(u) else np.nan))
        if tau is not None:
            self._log(TAU, rr.Scalars(float(tau)))

    def log_scalar(self, name: str, value: float, *, t: float | None = None) -> None:
        """Any scalar series ``metrics/<name>`` (e.g. ``clearance_m``, ``ssm_margin_m``)."""
        if not name or name.startswith("/") or name.endswith("/"):
            raise InputError(f"name must be a relative entity name, got {name!r}")
        self._at(t)
        self._log(f"metrics/{name}", rr.Scalars(float(value)))

    def log_state(self, state: str, *, t: float | None = None) -> None:
        """The monitor's state name (``monitor/state``)."""
        self._at(t)
        self._log(STATE, rr.TextLog(str(state), level="INFO"))

    def log_event(self, kind: str, message: str = "", *, t: float | None = None) -> None:
        """An event on ``monitor/events`` as text ``"<kind>: <message>"``.

        ``kind`` is a short word (``"replan"``, ``"hold"``, ``"fault"``,
        ``"resume"``, ...); :func:`read_recording` counts events by it.
        """
        kind = str(kind).strip()
        if not kind or ":" in kind:
            raise InputError(f"kind must be a non-empty word without ':', got {kind!r}")
        self._at(t)
        level = _EVENT_LEVELS.get(kind, "INFO")
        self._log(EVENTS, rr.TextLog(f"{kind}: {message}" if message else kind, level=level))
        self._event_counts[kind] += 1


def add_viz_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--rrd PATH`` and ``--spawn`` to a command's parser."""
    parser.add_argument("--rrd", type=Path, default=None, help="write a Rerun recording here")
    parser.add_argument(
        "--spawn", action="store_true", help="also open a Rerun viewer (when one is installed)"
    )


def recorder_from_args(args: argparse.Namespace, default_path: Path | None = None):
    """A :class:`RunRecorder` from ``--rrd``/``--spawn``, or None when neither asks for one."""
    path = getattr(args, "rrd", None) or default_path
    spawn = bool(getattr(args, "spawn", False))
    if path is None and not spawn:
        return None
    return RunRecorder(path, spawn=spawn)


@dataclass(frozen=True)
class RecordingSummary:
    """What a recording holds, read back with Rerun's own reader (:func:`read_recording`).

    Attributes
    ----------
    entity_paths : tuple of str
        Every logged entity path (without the leading ``/``), sorted.
    rows : dict
        Entity path -> number of logged rows (static and temporal).
    events : tuple of str
        The texts logged on ``monitor/events``, in time order.
    states : tuple of str
        The texts logged on ``monitor/state``, in time order.
    time_range_s : (float, float) or None
        Earliest and latest ``sim_time`` in the recording.
    """

    entity_paths: tuple[str, ...]
    rows: dict[str, int]
    events: tuple[str, ...]
    states: tuple[str, ...]
    time_range_s: tuple[float, float] | None

    def count_events(self, kind: str) -> int:
        """Number of ``monitor/events`` entries of ``kind`` (``"replan"``, ...)."""
        return sum(1 for e in self.events if e == kind or e.startswith(f"{kind}:"))


def _texts(chunks, entity: str) -> list[tuple[float, str]]:
    out = []
    for c in chunks:
        if c.entity_path.lstrip("/") != entity or c.is_static:
            continue
        batch = c.to_record_batch().to_pydict()
        times = batch.get(TIMELINE, [None] * c.num_rows)
        for when, text in zip(times, batch["TextLog:text"], strict=True):
            secs = when.total_seconds() if when is not None else float("nan")
            out.extend((secs, str(x)) for x in (text or []))
    out.sort(key=lambda x: x[0])
    return out


def read_recording(path: str | Path) -> RecordingSummary:
    """Read an ``.rrd`` file back with ``rerun.chunk.RrdReader`` and summarise it."""
    import rerun.chunk

    p = Path(path)
    if not p.is_file():
        raise InputError(f"recording {p} does not exist")
    chunks = rerun.chunk.RrdReader(str(p)).stream().to_chunks()
    rows: Counter[str] = Counter()
    t_min, t_max = np.inf, -np.inf
    for c in chunks:
        entity = c.entity_path.lstrip("/")
        if entity.startswith("__"):  # recording properties
            continue
        rows[entity] += c.num_rows
        if TIMELINE in c.timeline_names:
            ts = c.to_record_batch().column(TIMELINE).to_pylist()
            secs = [x.total_seconds() for x in ts if x is not None]
            if secs:
                t_min, t_max = min(t_min, min(secs)), max(t_max, max(secs))
    return RecordingSummary(
        entity_paths=tuple(sorted(rows)),
        rows=dict(rows),
        events=tuple(text for _, text in _texts(chunks, EVENTS)),
        states=tuple(text for _, text in _texts(chunks, STATE)),
        time_range_s=(float(t_min), float(t_max)) if np.isfinite(t_min) else None,
    )

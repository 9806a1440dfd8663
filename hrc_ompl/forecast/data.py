"""Data sets for the forecaster: windowing (30 -> 10), splits by clip, augmentation.

Splits are made on whole clips (:func:`split_clips`), never on overlapping
windows of one clip, so a test window never shares frames with a training
window. Augmentation works on clips before windowing: playback speed and
resampling phase (for recorded clips at a higher rate), and a left-right
mirror. Rotation about Z needs no augmentation: the network sees every
window in its heading frame (:mod:`hrc_ompl.forecast.features`).

The default data recipe (:func:`default_datasets`) is what ``hrc-ompl train``
uses for the shipped model.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.forecast.base import HISTORY_FRAMES, HORIZON, MIRROR
from hrc_ompl.forecast.motion import MotionClip

log = logging.getLogger(__name__)

#: Real clips of the shared CMU set used for training / validation / test by the default recipe.
#: Test = people (CMU subjects 06 and 01) and a skeleton convention (MotionBuilder)
#: never trained on.
REAL_TRAIN = ("IClone__002_02", "IClone__002_04", "IClone__002_05", "IClone__002_10",
              "IClone__005_01", "IClone__005_02")  # fmt: skip
REAL_VAL = ("IClone__002_06",)
REAL_TEST = ("IClone__006_01", "IClone__006_02", "IClone__006_14", "fairmotion__01_01")


def windows(
    clip: MotionClip, history: int = HISTORY_FRAMES, horizon: int = HORIZON, stride: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Cut a clip into ``(history, future, history_mask)`` windows.

    Returns ``(N, history, 15, 3)``, ``(N, horizon, 15, 3)`` and
    ``(N, history, 15)``. Windows whose *future* has a missing joint are
    skipped (they cannot be scored).
    """
    if history < 1 or horizon < 1 or stride < 1:
        raise InputError(
            f"history, horizon, stride must be >= 1, got {history}, {horizon}, {stride}"
        )
    L = history + horizon
    p, obs = clip.positions, clip.observed
    n = clip.n_frames - L + 1
    if n <= 0:
        empty = np.empty((0, history, *p.shape[1:]))
        return empty, np.empty((0, horizon, *p.shape[1:])), np.empty((0, history, p.shape[1]), bool)
    starts = np.arange(0, n, stride)
    idx = starts[:, None] + np.arange(L)[None]
    win, m = p[idx], obs[idx]
    ok = m[:, history:].all(axis=(1, 2))
    return win[ok, :history], win[ok, history:], m[ok, :history]


def mirror_clip(clip: MotionClip) -> MotionClip:
    """Left-right mirror: reflect X and swap left/right joints (a plausible new person)."""
    p = clip.positions[:, MIRROR].copy()
    p[..., 0] *= -1.0
    mask = None if clip.mask is None else clip.mask[:, MIRROR]
    return replace(clip, positions=p, mask=mask, name=clip.name + "_mirror")


def split_clips(
    clips: list[MotionClip], fractions: tuple[float, float, float] = (0.8, 0.1, 0.1), seed: int = 0
) -> tuple[list[MotionClip], list[MotionClip], list[MotionClip]]:
    """Random split of whole clips into train / validation / test lists."""
    if len(fractions) != 3 or min(fractions) < 0 or abs(sum(fractions) - 1) > 1e-9:
        raise InputError(f"fractions must be 3 non-negative numbers summing to 1, got {fractions}")
    order = np.random.default_rng(seed).permutation(len(clips))
    n_tr = int(round(fractions[0] * len(clips)))
    n_va = int(round(fractions[1] * len(clips)))
    pick = lambda ix: [clips[i] for i in ix]  # noqa: E731
    return pick(order[:n_tr]), pick(order[n_tr : n_tr + n_va]), pick(order[n_tr + n_va :])


@dataclass(frozen=True)
class WindowSet:
    """Stacked windows of several clips.

    histories ``(N, 30, 15, 3)``, futures ``(N, 10, 15, 3)``, masks ``(N, 30, 15)``,
    clip_ids ``(N,)`` index into ``clip_names``.
    """

    histories: NDArray[np.float64]
    futures: NDArray[np.float64]
    masks: NDArray[np.bool_]
    clip_ids: NDArray[np.int64]
    clip_names: tuple[str, ...]

    def __len__(self) -> int:
        return self.histories.shape[0]

    def subset(self, idx: NDArray) -> WindowSet:
        return WindowSet(self.histories[idx], self.futures[idx], self.masks[idx],
                         self.clip_ids[idx], self.clip_names)  # fmt: skip


def make_windows(clips: list[MotionClip], stride: int = 1) -> WindowSet:
    """Windows of every clip (10 Hz clips expected), stacked."""
    hs, fs, ms, ids = [], [], [], []
    for k, c in enumerate(clips):
        h, f, m = windows(c, stride=stride)
        hs.append(h)
        fs.append(f)
        ms.append(m)
        ids.append(np.full(len(h), k))
    if not hs:
        raise InputError("no clips given")
    return WindowSet(np.concatenate(hs), np.concatenate(fs), np.concatenate(ms),
                     np.concatenate(ids), tuple(c.name for c in clips))  # fmt: skip


def bvh_variants(
    path: str | Path,
    *,
    speeds: tuple[float, ...] = (1.0,),
    n_phases: int = 1,
    mirror: bool = False,
    rate_hz: float = 10.0,
) -> list[MotionClip]:
    """One BVH file loaded at several playback speeds and resampling phases (+ mirrors).

    Phases are spread over one output frame (``k / (n_phases * rate_hz)`` s);
    every variant keeps the clip's name prefix so splits stay by clip.
    """
    from hrc_ompl.forecast.bvh import load_bvh

    full = load_bvh(path, rate_hz=None)
    out = []
    for s in speeds:
        for k in range(n_phases):
            c = full.resampled(rate_hz, speed=s, phase_s=k * s / (n_phases * rate_hz))
            c = replace(c, name=f"{full.name}@x{s:g}p{k}")
            out.append(c)
            if mirror:
                out.append(mirror_clip(c))
    return out


def shared_mocap_dir() -> Path | None:
    """``../shared/mocap`` next to the repository (or ``$HRC_OMPL_MOCAP``), if present."""
    import os

    env = os.environ.get("HRC_OMPL_MOCAP")
    cands = [Path(env)] if env else []
    here = Path(__file__).resolve()
    cands += [p / "shared" / "mocap" for p in here.parents[2:4]]
    for c in cands:
        if c.is_dir():
            return c
    return None


@dataclass(frozen=True)
class DataRecipe:
    """What ``hrc-ompl train`` trains on (defaults build the shipped model).

    n_train/n_val/n_test_procedural: procedural clips (seeds 0/1/2) of
    ``clip_s`` seconds; ``mocap_dir``: folder of real BVH clips (None = the
    shared folder if present, "" = none); real clips are split by name
    (:data:`REAL_TRAIN`, :data:`REAL_VAL`, :data:`REAL_TEST`), training ones
    augmented with ``speeds`` x ``n_phases`` x mirror.
    """

    n_train_procedural: int = 80
    n_val_procedural: int = 16
    n_test_procedural: int = 24
    clip_s: float = 20.0
    procedural_stride: int = 2
    mocap_dir: str | None = None
    speeds: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.25)
    n_phases: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("n_train_procedural", "n_val_procedural", "n_test_procedural",
                     "procedural_stride", "n_phases"):  # fmt: skip
            if int(getattr(self, name)) < 0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.procedural_stride < 1 or self.n_phases < 1:
            raise InputError("procedural_stride and n_phases must be >= 1")
        if not self.speeds or min(self.speeds) <= 0:
            raise InputError(f"speeds must be positive, got {self.speeds}")


def default_datasets(
    recipe: DataRecipe = DataRecipe(), *, include_train: bool = True
) -> dict[str, WindowSet]:
    """Window sets ``train``, ``val`` (procedural + real), ``val_procedural``,
    ``test_procedural`` and, with the mocap folder, ``val_real`` and ``test_real``.

    ``include_train=False`` skips the (slow) training sets.
    """
    from hrc_ompl.forecast.procedural import procedural_dataset

    s = recipe.seed
    n_train = recipe.n_train_procedural if include_train else 0
    sets: dict[str, list[MotionClip]] = {
        "train": procedural_dataset(n_train, duration_s=recipe.clip_s, seed=s),
        "val": procedural_dataset(recipe.n_val_procedural, duration_s=recipe.clip_s, seed=s + 1),
        "test_procedural": procedural_dataset(
            recipe.n_test_procedural, duration_s=recipe.clip_s, seed=s + 2
        ),  # fmt: skip
    }
    strides = {"train": recipe.procedural_stride, "val": recipe.procedural_stride,
               "test_procedural": 1}  # fmt: skip
    out = {k: make_windows(v, stride=strides[k]) for k, v in sets.items() if v}
    out["val_procedural"] = out["val"]
    mdir = shared_mocap_dir() if recipe.mocap_dir is None else (
        Path(recipe.mocap_dir) if recipe.mocap_dir else None)  # fmt: skip
    if mdir is not None and mdir.is_dir():
        real: dict[str, list[MotionClip]] = {"train": [], "val": [], "test_real": []}
        plan = [(n, "train", True) for n in REAL_TRAIN] if include_train else []
        plan += [(n, "val", False) for n in REAL_VAL]
        plan += [(n, "test_real", False) for n in REAL_TEST]
        for name, key, aug in plan:
            f = mdir / f"{name}.bvh"
            if not f.is_file():
                log.warning("real clip %s not found in %s; skipped", name, mdir)
                continue
            if aug:
                real[key] += bvh_variants(f, speeds=recipe.speeds, n_phases=recipe.n_phases,
                                          mirror=True)  # fmt: skip
            else:
                real[key] += bvh_variants(f, n_phases=recipe.n_phases)
        for key, clips in real.items():
            if not clips:
                continue
            ws = make_windows(clips)
            out[key] = ws if key not in out else concat_windows(out[key], ws)
        if real["val"]:
            out["val_real"] = make_windows(real["val"])
    return out


def concat_windows(a: WindowSet, b: WindowSet) -> WindowSet:
    """Stack two window sets (clip ids of ``b`` are shifted)."""
    return WindowSet(
        np.concatenate([a.histories, b.histories]), np.concatenate([a.futures, b.futures]),
        np.concatenate([a.masks, b.masks]),
        np.concatenate([a.clip_ids, b.clip_ids + len(a.clip_names)]),
        a.clip_names + b.clip_names,
    )  # fmt: skip

"""Perception front end: lift + filter time per frame, synthetic render time, filter lag.

``hrc-ompl bench perception [--frames N] [--layout joints15|mediapipe33] [--json]``

A 1.75 m adult walks past a 320x240 RGB-D camera (3 m away, 2.2 m high,
looking down) with swinging arms; the synthetic camera renders each frame
with realistic depth and detector noise. Timed separately:

- ``render_ms_per_frame``: the synthetic camera (ray-cast depth, noise,
  simulated detector, IMU) -- a test fixture, not part of a real pipeline;
- ``lift_filter_ms_per_frame``: :meth:`PerceptionPipeline.process` for one
  person (depth read-out, IMU tilt, surface correction, plausibility, 33->15,
  Kalman filter), the issue's target being <= 1 ms;
- the constant-velocity Kalman filter's added lag on a ramp and on
  sinusoidal reaches (and the One-Euro filter's, for comparison).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

TARGET_MS = 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=200, help="frames to time (default 200)")
    parser.add_argument(
        "--layout",
        choices=("joints15", "mediapipe33"),
        default="mediapipe33",
        help="landmark layout the detector reports (default mediapipe33)",
    )
    parser.add_argument(
        "--noise",
        choices=("realistic", "none"),
        default="realistic",
        help="depth/detector noise of the synthetic camera",
    )
    parser.add_argument("--width", type=int, default=320, help="image width (px)")
    parser.add_argument("--height", type=int, default=240, help="image height (px)")
    parser.add_argument("--seed", type=int, default=0)


def _walk(n: int, rate_hz: float = 10.0) -> np.ndarray:
    from hrc_ompl.human import JOINT_INDEX as J
    from hrc_ompl.perception import reference_skeleton
    from hrc_ompl.perception.synthetic import _rodrigues

    out = []
    axis = np.array([-math.sin(0.5), math.cos(0.5), 0.0])
    for k in range(n):
        t = k / rate_hz
        y = -1.2 + 0.6 * ((t % 8.0) if (t // 8.0) % 2 == 0 else 8.0 - t % 8.0) / 2.0
        sk = reference_skeleton(1.75, (0.0, y), facing_rad=0.5)
        for side, sgn in (("L", 1.0), ("R", -1.0)):
            ang = sgn * 0.4 * math.sin(2 * math.pi * 0.8 * t)
            sho = sk[J[f"{side}SHO"]]
            for name in (f"{side}AEL", f"{side}WPS"):
                sk[J[name]] = sho + _rodrigues(sk[J[name]] - sho, axis, ang)
        out.append(sk)
    return np.array(out)


def run(args: argparse.Namespace) -> dict:
    from hrc_ompl.perception import (
        CameraIntrinsics,
        CameraMount,
        KalmanJointFilter,
        OneEuroJointFilter,
        SyntheticCameraConfig,
        SyntheticRGBDCamera,
        measure_lag,
    )

    n = max(10, int(args.frames))
    intr = CameraIntrinsics.from_fov(args.width, args.height, 70.0)
    mount = CameraMount.looking_at((3.0, 0.0, 2.2), (0.0, 0.0, 1.0))
    cfg = (
        SyntheticCameraConfig.realistic(args.layout)
        if args.noise == "realistic"
        else SyntheticCameraConfig(layout=args.layout)
    )
    cam = SyntheticRGBDCamera(intr, mount, config=cfg, seed=args.seed)
    motion = _walk(n + 5)
    cam.capture(0.0, motion[0])  # compile the kernels outside the timings
    t0 = time.perf_counter()
    frames = [cam.capture(0.1 * (k + 1), motion[k]) for k in range(n + 5)]
    render_ms = (time.perf_counter() - t0) / len(frames) * 1e3

    pipe = cam.pipeline
    for f in frames[:5]:
        pipe.process(f)  # warm-up (numba, caches)
    pipe.reset()
    for key in ("lift", "filter"):
        pipe.timings_s[key] = 0.0
    pipe.timings_s["frames"] = 0
    errs, seen = [], []
    w0, c0 = time.perf_counter(), time.process_time()
    obs = [pipe.process(f) for f in frames[5:]]
    wall = (time.perf_counter() - w0) / n * 1e3
    cpu = (time.process_time() - c0) / n * 1e3
    for o, m in zip(obs, motion[5:], strict=True):
        e = np.linalg.norm(o.joints - m, axis=-1)
        errs.append(e[o.mask])
        seen.append(o.mask.mean())
    e = np.concatenate(errs)

    lag = {
        "filter_lag_ms_ramp": measure_lag(KalmanJointFilter, motion="ramp", speed_mps=1.5).lag_s,
        "filter_lag_ms_sine": measure_lag(
            KalmanJointFilter, motion="sine", frequency_hz=0.5, amplitude_m=0.3
        ).lag_s,
        "filter_lag_ms_sine_1hz": measure_lag(
            KalmanJointFilter, motion="sine", frequency_hz=1.0, amplitude_m=0.3
        ).lag_s,
        "one_euro_lag_ms_ramp": measure_lag(OneEuroJointFilter, motion="ramp", speed_mps=1.5).lag_s,
    }
    noisy = measure_lag(KalmanJointFilter, motion="sine", noise_m=0.015, seed=args.seed)
    return {
        "frames": n,
        "layout": args.layout,
        "noise": args.noise,
        "image": f"{args.width}x{args.height}",
        "lift_filter_ms_per_frame": round(wall, 4),
        "lift_filter_cpu_ms_per_frame": round(cpu, 4),
        "lift_ms_per_frame": round(pipe.timings_s["lift"] / n * 1e3, 4),
        "filter_ms_per_frame": round(pipe.timings_s["filter"] / n * 1e3, 4),
        "render_ms_per_frame": round(render_ms, 3),
        "target_ms_per_frame": TARGET_MS,
        "meets_target": bool(wall <= TARGET_MS),
        "joint_error_median_m": round(float(np.median(e)), 4),
        "joint_error_p90_m": round(float(np.percentile(e, 90)), 4),
        "joint_error_max_m": round(float(e.max()), 4),
        "observed_fraction": round(float(np.mean(seen)), 3),
        **{k: round(v * 1e3, 1) for k, v in lag.items()},
        "filter_rms_noise_ratio": round(noisy.rms_error_m / noisy.raw_rms_error_m, 3),
    }


def render(r: dict) -> str:
    ok = "meets" if r["meets_target"] else "MISSES"
    lines = [
        f"perception bench: {r['frames']} frames, {r['layout']}, {r['image']}, noise={r['noise']}",
        f"  lift + filter   {r['lift_filter_ms_per_frame']:.3f} ms/frame wall "
        f"({r['lift_filter_cpu_ms_per_frame']:.3f} CPU; lift {r['lift_ms_per_frame']:.3f}, "
        f"filter {r['filter_ms_per_frame']:.3f}) -- {ok} the {r['target_ms_per_frame']} ms target",
        f"  synthetic render {r['render_ms_per_frame']:.2f} ms/frame (test fixture, untimed above)",
        f"  joint error     median {r['joint_error_median_m'] * 100:.1f} cm, "
        f"p90 {r['joint_error_p90_m'] * 100:.1f} cm, max {r['joint_error_max_m'] * 100:.1f} cm; "
        f"observed {r['observed_fraction'] * 100:.0f} % of joints",
        f"  Kalman lag      ramp {r['filter_lag_ms_ramp']:.1f} ms, 0.5 Hz reach "
        f"{r['filter_lag_ms_sine']:.1f} ms, 1 Hz reach {r['filter_lag_ms_sine_1hz']:.1f} ms; "
        f"noise x{r['filter_rms_noise_ratio']:.2f}",
        f"  One-Euro lag    ramp {r['one_euro_lag_ms_ramp']:.1f} ms (for comparison)",
    ]
    return "\n".join(lines)

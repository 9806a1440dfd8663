"""Capsule artificial-potential-field (APF) collision risk, batched over configurations.

``U(q) = Σ_i Σ_j Σ_k w_i Φ(d_ijk)`` over pose steps ``i`` (the current pose
and the forecast, 10 Hz), robot surface samples ``j`` and human capsules
``k`` (15 per person: 14 bones + head), with ``d_ijk`` the signed distance
from sample ``j`` to capsule ``k`` at step ``i`` and Φ as in DESIGN.md
(:func:`phi`). A configuration is unsafe when ``U >= τ`` (τ = 20).

>>> from hrc_ompl.risk import RiskConfig, RiskField
>>> field = RiskField(robot, poses)          # poses (H+1, 15, 3), or a list of people
>>> field.total(q)                           # (B,) U; +inf if the person is unknown
>>> field.exceeds(q)                         # (B,) U >= τ with early exit (cheap gate)

Defaults and what they mean
---------------------------
``d_th_m = 0.6``, ``samples_per_capsule = 14`` (two cap tips + 3 rings of
4 on each of the UR16e's 7 link capsules: 98 samples), weights
``w_i = 0.8^i / Σ 0.8^k`` (sum 1: for a person standing still ``U`` is the
one-step sum and τ does not depend on the horizon length), human radii from
:class:`hrc_ompl.human.HumanModel`. Measured with the UR16e in four
pick-and-place poses over the table (``hrc_ompl.robot.UR16e``):

- a person walking straight at the arm, pose held (zero-velocity forecast),
  24 approaches (4 poses x 6 directions): ``U`` first reaches τ at a
  robot-human capsule clearance of 0.29-0.44 m (median 0.38 m);
- a person leaning in and reaching with one arm (24 random reaches):
  0.285-0.43 m (median 0.38 m);
- walking at 1 m/s with a perfect constant-velocity forecast: 0.79-1.07 m
  (median 0.95 m) -- the forecast is what makes the field proactive;
- at first contact ``U`` was >= 92 in every case (>= 4.5 τ);
- a person standing still 1.0 m from the base puts ``U >= τ`` on 7.6 % of
  uniformly random configurations, more than half of them within 0.3 m of
  the person (4.3 % of all configurations): the rest of the workspace is free.

Backends: a fused numba kernel (default), vectorised numpy, torch (CPU or
GPU), a literal triple-loop reference and ``numba_v1`` (the first fused
kernel, kept as the benchmark baseline); they agree to 1e-6. Missing
joints, spread and several people: see :class:`RiskField`.

Speed (``hrc-ompl bench risk``): the numba kernel culls (link, capsule,
step) pairs with exact distance bounds before the per-sample distances
(:mod:`hrc_ompl.risk._numba`), so a walk-by costs a few microseconds per
configuration; with nothing to cull (a person wrapped around the arm) every
one of the 98 x 15 x 11 = 16 170 sample distances is computed, ~12x
slower. Batches of >= 512 configurations use numba's threads
(``RiskConfig.parallel``); a planner's batches of 10-200 run serially.
"""

from hrc_ompl.risk.config import BACKENDS, RiskConfig, default_weights, phi
from hrc_ompl.risk.field import ClosestPairs, RiskField

__all__ = ["BACKENDS", "ClosestPairs", "RiskConfig", "RiskField", "default_weights", "phi"]

"""Settings and result types of the A-RRT* planner (no OMPL imports)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError

__all__ = ["ARRTstarConfig", "PlanResult", "PlanStatus"]


class PlanStatus(enum.Enum):
    """Outcome of a plan, named after OMPL's ``PlannerStatus`` values."""

    EXACT_SOLUTION = "exact solution"
    TIMEOUT = "timeout"
    INVALID_START = "invalid start"
    INVALID_GOAL = "invalid goal"


@dataclass(frozen=True)
class ARRTstarConfig:
    """Settings of A-RRT* (defaults: the paper's operating point where it gives one).

    Attributes
    ----------
    range_rad : float
        Steering step Δ (rad, Euclidean over the joints): a tree grows at
        most this far toward a sample per iteration. 1.2 (was 0.6): on
        ``hrc-ompl bench planners`` the detours around a person beside the
        base need about half the iterations (p95 planning time about 2.5x
        lower) for paths about 3 % longer.
    goal_bias : float
        Probability that a sample is exactly the other tree's root (10 %).
    gaussian_sigma_rad : float
        Standard deviation (rad, per joint) of the Gaussian samples around
        the other tree's root.
    gaussian_fraction : float
        Probability of a Gaussian sample; the remaining
        ``1 - goal_bias - gaussian_fraction`` are uniform over the space.
    rewire : bool
        RRT*-style choose-parent and rewiring of neighbours within
        ``rewire_radius_rad`` (by the objective's cost).
    rewire_radius_rad : float
        Neighbourhood radius for rewiring (rad).
    rewire_neighbors : int
        At most this many nearest neighbours are considered.
    max_nodes : int
        Node budget of one attempt (both trees; the paper reports 200).
        When it is spent without a solution the trees restart (new samples)
        until ``max_attempts`` or the time limit.
    max_attempts : int or None
        Attempts before giving up (None: until the time limit). With a
        bound, the planner's result no longer depends on machine speed.
    tau : float or None
        APF threshold override (None: the risk field's τ).
    risk_margin : float
        New configurations (tree nodes, edge and shortcut points) must have
        ``U < (1 - risk_margin) τ``; only start and goal are judged by τ
        itself, reached through monotone ramps (:mod:`hrc_ompl.validity.core`).
        The margin keeps smoothed paths from grazing τ between the checked
        points (a dense re-check at other points would then find U = τ + ε).
    collision_margin : bool
        Edge points keep a signed distance above the edge resolution's
        ``step_m`` from the workcell and between robot parts, which proves
        the continuous segment collision-free (roots closer than that are
        exempt on their own edges).
    risk_weight : float
        λ_H of the objective, ``cost = length + λ_H ∫U ds`` (rad per unit U).
    escape : bool
        Plan out of a start whose risk is already ``U >= τ`` by edges that
        strictly decrease U until it is below τ (see :mod:`hrc_ompl.validity.core`).
    exact_goal : bool
        :func:`~hrc_ompl.planners.plan_joint_path` always keeps the executed
        (unwrapped) path inside the URDF limits, and by default reaches the
        goal *modulo 2π*: where the short way round crosses the ±π seam the
        path ends a full turn from the goal value given
        (``PlanResult.goal_offset_rad``). True demands the goal values
        exactly: the trees must then meet with equal unwrapped values, which
        the modulo-2π steering often cannot do within the budget (measured:
        most seam-crossing problems time out) — give the goal in the branch
        you want instead. Inside OMPL the SO2 space defines the goal modulo
        2π and this is not used.
    smoothing : bool
        Shortcut the path afterwards (every shortcut is re-checked).
    smoothing_rounds : int
        Shortcut rounds (one batched check each). 6 (was 8): on the planner
        benchmark 8 rounds gave 2 % shorter paths for 12 % more time at the
        median (``hrc-ompl bench planners``).
    shortcut_candidates : int
        Random shortcuts checked per round.
    sample_batch : int
        Candidate samples drawn and APF-pruned per batched call.
    connect_max_points : int
        Checked points per connection attempt (longer lines are truncated).
    risk_stride : int
        During the search the APF risk is evaluated on every
        ``risk_stride``-th checked point of an edge (collision on all of
        them); the final path's remaining points are evaluated before it is
        returned, and if one of them reaches τ the search is rerun with
        every point checked. 1 checks everything at once.
    resolution_fraction : float
        Edge resolution: largest surface motion between checks as a fraction
        of the smallest capsule radius (:class:`~hrc_ompl.validity.EdgeResolution`).
    kernel_threads : int or None
        Threads of the numba kernels (risk, collision) while planning, set
        for the calling thread and restored afterwards. The planner's batches
        are tens to hundreds of configurations, where thread start-up costs
        more than it saves on a loaded machine (measured: a 1-configuration
        risk call took 28 ms with 2 threads on a loaded 2-core machine,
        0.2 ms with 1). On an idle machine 2 threads help: the compiled
        segment check spreads risk batches of 8 or more over them (planner
        benchmark, idle 2 cores: p50 15.6 vs 17.6 ms, p95 75 vs 86 ms, same
        paths). None leaves numba's setting alone.
    seed : int or None
        Seed of the planner's generator (None: drawn from OMPL's RNG when run
        inside OMPL, from fresh entropy otherwise).
    """

    range_rad: float = 1.2
    goal_bias: float = 0.1
    gaussian_sigma_rad: float = 0.7
    gaussian_fraction: float = 0.5
    rewire: bool = False
    rewire_radius_rad: float = 1.0
    rewire_neighbors: int = 8
    max_nodes: int = 200
    max_attempts: int | None = None
    tau: float | None = None
    risk_margin: float = 0.05
    collision_margin: bool = True
    risk_weight: float = 0.05
    escape: bool = True
    exact_goal: bool = False
    smoothing: bool = True
    smoothing_rounds: int = 6
    shortcut_candidates: int = 8
    sample_batch: int = 32
    connect_max_points: int = 96
    risk_stride: int = 3
    resolution_fraction: float = 0.5
    kernel_threads: int | None = 1
    seed: int | None = None

    def __post_init__(self) -> None:
        require_positive(self.range_rad, "range_rad")
        require_positive(self.gaussian_sigma_rad, "gaussian_sigma_rad")
        require_positive(self.rewire_radius_rad, "rewire_radius_rad")
        require_positive(self.risk_weight, "risk_weight", allow_zero=True)
        require_positive(self.resolution_fraction, "resolution_fraction")
        if not (0.0 <= float(self.risk_margin) < 1.0):
            raise InputError(f"risk_margin must be in [0, 1), got {self.risk_margin!r}")
        for name in ("goal_bias", "gaussian_fraction"):
            v = getattr(self, name)
            if not (0.0 <= float(v) <= 1.0):
                raise InputError(f"{name} must be in [0, 1], got {v!r}")
        if self.goal_bias + self.gaussian_fraction > 1.0 + 1e-12:
            raise InputError(
                "goal_bias + gaussian_fraction must be <= 1, got "
                f"{self.goal_bias} + {self.gaussian_fraction}"
            )
        for name, lo in (
            ("max_nodes", 2),
            ("rewire_neighbors", 1),
            ("smoothing_rounds", 0),
            ("shortcut_candidates", 1),
            ("sample_batch", 1),
            ("connect_max_points", 2),
            ("risk_stride", 1),
        ):
            v = getattr(self, name)
            if int(v) != v or v < lo:
                raise InputError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.max_attempts is not None and (
            int(self.max_attempts) != self.max_attempts or self.max_attempts < 1
        ):
            raise InputError(
                f"max_attempts must be None or an integer >= 1, got {self.max_attempts!r}"
            )
        if self.tau is not None:
            require_positive(self.tau, "tau")
        if self.kernel_threads is not None and (
            int(self.kernel_threads) != self.kernel_threads or self.kernel_threads < 1
        ):
            raise InputError(
                f"kernel_threads must be None or an integer >= 1, got {self.kernel_threads!r}"
            )
        if self.seed is not None and (int(self.seed) != self.seed or self.seed < 0):
            raise InputError(f"seed must be None or an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class PlanResult:
    """What a plan produced (:func:`~hrc_ompl.planners.plan_joint_path`).

    Attributes
    ----------
    status : PlanStatus
    reason : str
        Why it failed (empty on success), or notes.
    path : (N, 6) ndarray or None
        Waypoints (rad) the robot executes, ``path[0] == start`` exactly and
        continuous (unwrapped) joint values; ``path[-1]`` equals the goal
        modulo 2π on periodic joints (see ``goal_offset_rad``). Consecutive
        waypoints are joined by straight joint-space segments, each checked
        at the planner's edge resolution. None on failure.
    planning_time_s : float
        Wall-clock time of the call (s).
    nodes_explored : int
        Tree nodes created, both trees, all attempts.
    nodes_used : int
        Tree nodes on the solution before smoothing.
    cost : float
        Objective ``length + λ_H ∫U ds`` of ``path`` (nan on failure).
    length_rad : float
        Joint-space length of ``path`` (rad, Euclidean).
    goal_offset_rad : (6,) ndarray or None
        ``path[-1] - goal``: multiples of 2π where a joint crossed the ±π seam.
    within_limits : bool
        The unwrapped path stays inside the URDF joint limits.
    planner : str
        Which planner produced it.
    tree_edges : (E, 2, 6) ndarray or None
        A-RRT*'s search trees (both, of the last attempt) as parent → child
        edges in joint space (rad, wrapped to [-π, π) on periodic joints;
        forward kinematics of the two ends gives the drawn segment). Empty
        ``(0, 2, 6)`` when the direct motion was admissible (no tree grown);
        None for OMPL planners.
    """

    status: PlanStatus
    reason: str
    path: NDArray[np.float64] | None
    planning_time_s: float
    nodes_explored: int = 0
    nodes_used: int = 0
    cost: float = math.nan
    length_rad: float = math.nan
    goal_offset_rad: NDArray[np.float64] | None = None
    within_limits: bool = True
    planner: str = "arrtstar"
    tree_edges: NDArray[np.float64] | None = None

    @property
    def ok(self) -> bool:
        """True for an exact solution."""
        return self.status is PlanStatus.EXACT_SOLUTION

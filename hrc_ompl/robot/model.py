"""Robot models loaded from URDF: joint limits, batched FK, capsules, UR16e IK.

>>> from hrc_ompl.robot import UR16e
>>> robot = UR16e()
>>> robot.capsules(robot.home).shape      # (B, L, 2, 3)
(1, 7, 2, 3)

Frames: world = the URDF root link (robot base at the origin, Z up). All
poses are 4x4 world-from-frame transforms (m, rad).
"""

from __future__ import annotations

import logging
import math
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_batch, as_float_array
from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.robot.chain import KinematicChain
from hrc_ompl.robot.limits import clip_to_limits, within_limits, wrap_angle
from hrc_ompl.robot.urdf import parse_urdf

__all__ = ["RobotModel", "UR16e", "default_urdf_path", "load_robot"]

logger = logging.getLogger(__name__)

BACKENDS = ("numba", "numpy")
_URDF_FILES = {"ur16e": "ur16e.urdf"}


def default_urdf_path(name: str = "ur16e") -> Path:
    """Locate a shipped URDF: package data (wheel) first, then ``<repo>/urdf/`` (editable).

    Raises
    ------
    ModelFileError
        Neither location holds the file.
    """
    try:
        fname = _URDF_FILES[name]
    except KeyError:
        raise InputError(f"name must be one of {sorted(_URDF_FILES)}, got {name!r}") from None
    tried = []
    try:
        res = resources.files("hrc_ompl") / "urdf" / fname
        if res.is_file():
            return Path(str(res))
        tried.append(str(res))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - namespace oddities
        pass
    repo = Path(__file__).resolve().parents[2] / "urdf" / fname
    if repo.is_file():
        return repo
    tried.append(str(repo))
    raise ModelFileError(f"URDF file {fname!r} not found; looked in {tried}")


class RobotModel:
    """A serial/tree robot from a URDF with batched kinematics and capsule geometry.

    Parameters
    ----------
    urdf_path : str or Path
        The URDF file (collision geometry: ``<capsule>`` or ``<sphere>``).
    tool_link : str, optional
        Link whose pose :meth:`tool_pose` returns; default ``"tool0"`` when
        the URDF has it, else the last link in file order.
    backend : {"numba", "numpy"}
        ``"numba"``: fused compiled kernels (fast, the default); ``"numpy"``:
        the plain reference path. Both give the same numbers to ~1e-15.

    Attributes
    ----------
    joint_names : tuple of str
        The n moving joints, the column order of ``q``.
    lower, upper : (n,) ndarray
        Position limits (rad).
    velocity_limits, effort_limits : (n,) ndarray
        From the URDF ``<limit>`` (rad/s, N·m).
    link_names : tuple of str
        The K links in URDF order (the K axis of :meth:`link_poses`).
    capsule_links : tuple of str
        The link of each of the L capsules.
    capsule_radii : (L,) ndarray
        Capsule radii (m).
    capsule_local : (L, 2, 3) ndarray
        Capsule segment end points in their link frames (m).
    """

    def __init__(
        self,
        urdf_path: str | Path,
        *,
        tool_link: str | None = None,
        backend: str = "numba",
    ) -> None:
        if backend not in BACKENDS:
            raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.urdf_path = Path(urdf_path)
        self.urdf = parse_urdf(self.urdf_path)
        self.name = self.urdf.name
        self.chain = KinematicChain.from_urdf(self.urdf)
        ch = self.chain
        if tool_link is None:
            tool_link = "tool0" if "tool0" in ch.link_names else ch.link_names[-1]
        elif tool_link not in ch.link_names:
            raise ModelFileError(f"{self.urdf_path}: tool link {tool_link!r} is not a <link>")
        self.tool_link = tool_link
        self._tool_slot = ch.link_names.index(tool_link)
        self._tool_order = ch.needed_for(np.array([self._tool_slot]))
        self._cap_order = ch.needed_for(ch.cap_link)
        self.backend = backend
        self._kernels = None
        #: Capsules added by :meth:`with_payload` (the last ones of the list).
        self.payload_capsules = 0

    # ---------------------------------------------------------- properties
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joint_names

    @property
    def dof(self) -> int:
        """Number of joints n."""
        return self.chain.n_joints

    @property
    def lower(self) -> NDArray[np.float64]:
        return self.chain.lower.copy()

    @property
    def upper(self) -> NDArray[np.float64]:
        return self.chain.upper.copy()

    @property
    def velocity_limits(self) -> NDArray[np.float64]:
        return self.chain.velocity.copy()

    @property
    def effort_limits(self) -> NDArray[np.float64]:
        return self.chain.effort.copy()

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.chain.link_names

    @property
    def capsule_links(self) -> tuple[str, ...]:
        return tuple(self.chain.link_names[k] for k in self.chain.cap_link)

    @property
    def capsule_radii(self) -> NDArray[np.float64]:
        return self.chain.cap_radius.copy()

    @property
    def capsule_local(self) -> NDArray[np.float64]:
        return self.chain.cap_local.copy()

    @property
    def home(self) -> NDArray[np.float64]:
        """The all-zero configuration, ``(n,)``."""
        return np.zeros(self.dof)

    # -------------------------------------------------------------- inputs
    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        if (
            type(q) is np.ndarray
            and q.dtype == np.float64
            and q.ndim == 2
            and q.shape[1] == self.dof
            and q.flags.c_contiguous
            and math.isfinite(q.sum())
        ):
            return q  # already a finite (B, n) batch: the planners' hot path skips as_batch
        arr, _ = as_batch(q, "q", self.dof)
        return np.ascontiguousarray(arr)

    def _k(self):
        if self._kernels is None and self.backend == "numba":
            from hrc_ompl.robot import _fk_kernels

            self._kernels = _fk_kernels
        return self._kernels

    # ------------------------------------------------------------------ FK
    def link_poses(self, q: ArrayLike) -> NDArray[np.float64]:
        """World pose of every link.

        Parameters
        ----------
        q : (B, n) or (n,) array
            Joint positions (rad); a single vector gives a batch of one.

        Returns
        -------
        (B, K, 4, 4) ndarray
            World-from-link transforms, links in :attr:`link_names` order.

        Raises
        ------
        InputError
            Wrong shape, or NaN/inf in ``q``.
        """
        q = self._q(q)
        k = self._k()
        if k is None:
            return self.chain.link_poses_numpy(q)
        ch = self.chain
        out = np.empty((q.shape[0], len(ch.link_names), 4, 4))
        k.link_poses_kernel(q, ch.order, ch.parent, ch.origin, ch.axis, ch.jtype, ch.qidx, out)
        return out

    def capsules(self, q: ArrayLike) -> NDArray[np.float64]:
        """World-frame capsule segments (radii: :attr:`capsule_radii`).

        Parameters
        ----------
        q : (B, n) or (n,) array
            Joint positions (rad).

        Returns
        -------
        (B, L, 2, 3) ndarray
            Segment end points (m), capsules in :attr:`capsule_links` order.
        """
        q = self._q(q)
        ch = self.chain
        k = self._k()
        if k is None:
            poses = ch.link_poses_numpy(q)[:, ch.cap_link]  # (B, L, 4, 4)
            return (
                np.einsum("blij,lej->blei", poses[..., :3, :3], ch.cap_local)
                + poses[:, :, None, :3, 3]
            )
        out = np.empty((q.shape[0], len(ch.cap_link), 2, 3))
        k.capsules_kernel(
            q,
            self._cap_order,
            ch.parent,
            ch.origin,
            ch.axis,
            ch.jtype,
            ch.qidx,
            ch.cap_link,
            ch.cap_local,
            out,
        )
        return out

    def tool_pose(self, q: ArrayLike) -> NDArray[np.float64]:
        """World pose of :attr:`tool_link` (the flange frame ``tool0``): q (B, n) -> (B, 4, 4)."""
        q = self._q(q)
        ch = self.chain
        k = self._k()
        if k is None:
            return ch.link_poses_numpy(q)[:, self._tool_slot]
        out = np.empty((q.shape[0], 4, 4))
        k.single_pose_kernel(
            q,
            self._tool_order,
            ch.parent,
            ch.origin,
            ch.axis,
            ch.jtype,
            ch.qidx,
            self._tool_slot,
            out,
        )
        return out

    def with_payload(
        self, segment_m: ArrayLike, radius_m: float, *, link: str | None = None
    ) -> RobotModel:
        """A copy of this model with one more capsule, rigidly attached to ``link``.

        For what the arm holds (a gripper and the object it carries): the new
        capsule is the last of :attr:`capsule_links`, so every per-capsule
        array of the copy starts with this model's ``L`` capsules unchanged and
        ends with the payload. The kinematics are shared.

        Parameters
        ----------
        segment_m : (2, 3) array
            The capsule's segment end points in ``link``'s frame (m).
        radius_m : float
            Its radius (m, > 0).
        link : str, optional
            Default :attr:`tool_link` (``tool0``, the flange; z along the tool).

        Raises
        ------
        InputError
            Bad shape, non-finite points, radius <= 0 or an unknown link.
        """
        import copy
        from dataclasses import replace

        seg = as_float_array(segment_m, "segment_m", shape_tail=(2, 3))
        if seg.shape != (2, 3):
            raise InputError(f"segment_m must have shape (2, 3), got {seg.shape}")
        r = float(radius_m)
        if not (math.isfinite(r) and r > 0.0):
            raise InputError(f"radius_m must be finite and > 0, got {radius_m!r}")
        name = self.tool_link if link is None else link
        if name not in self.chain.link_names:
            raise InputError(f"link must be one of {self.chain.link_names}, got {link!r}")
        ch = self.chain
        slot = ch.link_names.index(name)
        out = copy.copy(self)
        out.chain = replace(
            ch,
            cap_link=np.append(ch.cap_link, np.int64(slot)).astype(np.int64),
            cap_local=np.ascontiguousarray(np.concatenate([ch.cap_local, seg[None]], axis=0)),
            cap_radius=np.append(ch.cap_radius, r),
        )
        out._cap_order = out.chain.needed_for(out.chain.cap_link)
        out.payload_capsules = self.payload_capsules + 1
        return out

    def torch_kinematics(self, device=None, dtype=None):
        """The same FK on torch tensors (``device`` default: CPU; ``dtype`` default float64).

        Returns
        -------
        hrc_ompl.robot.torch_kinematics.TorchKinematics
        """
        from hrc_ompl.robot.torch_kinematics import TorchKinematics

        return TorchKinematics(self.chain, device=device, dtype=dtype, tool_link=self.tool_link)

    # -------------------------------------------------------------- limits
    def within_limits(self, q: ArrayLike, *, tol: float = 0.0) -> NDArray[np.bool_]:
        """``(B,)`` bool: every joint inside its URDF limits (± ``tol`` rad)."""
        q, _ = as_batch(q, "q", self.dof, finite=False)
        return within_limits(q, self.chain.lower, self.chain.upper, tol=tol)

    def clip_to_limits(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` clipped into the URDF limits, ``(B, n)``."""
        q = self._q(q)
        return clip_to_limits(q, self.chain.lower, self.chain.upper)

    def random_configurations(
        self, n: int, rng: np.random.Generator | int | None = None
    ) -> NDArray[np.float64]:
        """``(n, dof)`` configurations drawn uniformly inside the joint limits.

        ``rng``: a Generator or a seed (None draws a fresh seed).
        """
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        lo, hi = self.chain.lower, self.chain.upper
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            lo = np.where(np.isfinite(lo), lo, -np.pi)
            hi = np.where(np.isfinite(hi), hi, np.pi)
        return gen.uniform(lo, hi, size=(int(n), self.dof))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(urdf={str(self.urdf_path)!r}, dof={self.dof}, "
            f"links={len(self.link_names)}, capsules={len(self.capsule_links)}, "
            f"backend={self.backend!r})"
        )


class UR16e(RobotModel):
    """The Universal Robots UR16e from ``urdf/ur16e.urdf``, with analytic IK.

    Parameters
    ----------
    urdf_path : str or Path, optional
        Another UR-type URDF; default: the shipped ``ur16e.urdf``
        (:func:`default_urdf_path`).
    backend : {"numba", "numpy"}
        FK implementation, see :class:`RobotModel`.

    Notes
    -----
    Joint order: shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2,
    wrist_3. At ``q = 0`` the arm lies horizontal along world −X; the usual
    upright pose is ``(0, −π/2, 0, −π/2, 0, 0)``.
    """

    def __init__(self, urdf_path: str | Path | None = None, *, backend: str = "numba") -> None:
        super().__init__(
            default_urdf_path("ur16e") if urdf_path is None else urdf_path,
            tool_link="tool0",
            backend=backend,
        )
        if self.dof != 6:
            raise ModelFileError(f"{self.urdf_path}: a UR16e has 6 joints, the URDF has {self.dof}")
        self._ik = None

    @property
    def upright(self) -> NDArray[np.float64]:
        """The upright (candle) configuration ``(0, −π/2, 0, −π/2, 0, 0)``."""
        return np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])

    def ik(
        self, T: ArrayLike, *, near: ArrayLike | None = None, tol: float = 1e-9
    ) -> NDArray[np.float64]:
        """All closed-form inverse-kinematics solutions for a flange pose.

        Parameters
        ----------
        T : (4, 4) array
            Desired world pose of ``tool0`` (m, rad).
        near : (6,) array, optional
            Sort the solutions by joint-space distance ``‖wrap(q − near)‖``
            (closest first), e.g. the current configuration.
        tol : float
            Solutions are kept when FK reproduces ``T`` to ``1e3·tol`` m in
            position and rotation (``tol`` is also the slack on the
            reachability tests).

        Returns
        -------
        (n, 6) ndarray
            ``n <= 8`` distinct solutions, each joint wrapped to ``[-π, π)``;
            ``(0, 6)`` when the pose is out of reach (no exception). At a
            wrist singularity (``sin θ5 = 0``) θ6 is set to 0.
        """
        from hrc_ompl.robot.ik import URAnalyticIK

        T = as_float_array(T, "T")
        if T.shape != (4, 4):
            raise InputError(f"T must have shape (4, 4), got {T.shape}")
        if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0)):
            raise InputError(f"T's last row must be (0, 0, 0, 1), got {T[3]}")
        if self._ik is None:
            self._ik = URAnalyticIK.from_robot(self)
        sol = self._ik.solve(T, tol=tol)
        if near is not None:
            ref, _ = as_batch(near, "near", 6)
            sol = sol[np.argsort(np.linalg.norm(wrap_angle(sol - ref), axis=1), kind="stable")]
        return sol


def load_robot(name_or_path: str | Path = "ur16e", **kwargs) -> RobotModel:
    """Load a robot by name (``"ur16e"``) or from a URDF path.

    ``kwargs`` go to the model class (``backend=...``).
    """
    if str(name_or_path).lower() == "ur16e":
        return UR16e(**kwargs)
    path = Path(name_or_path)
    if path.suffix.lower() == ".urdf" or path.exists():
        if "ur16e" in path.name.lower():
            return UR16e(path, **kwargs)
        return RobotModel(path, **kwargs)
    raise InputError(f"name_or_path must be 'ur16e' or a URDF file path, got {name_or_path!r}")

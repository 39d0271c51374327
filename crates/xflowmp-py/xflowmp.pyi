"""XFlowMP from Python: plan task-conditioned robot motions with the Rust planner.

Motions are float32 arrays ``[n, L, 3d]``, channels last: ``[..., :d]`` positions,
``[..., d:2d]`` velocities, ``[..., 2d:]`` accelerations. Plans come in physical units (the data
set's positions, per second); the metrics are defined in normalised units (pass a
``Normaliser`` to give them physical motions).
"""

import os
from typing import Any, Literal, Optional, Sequence, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = Union[npt.NDArray[np.float32], npt.NDArray[np.float64], Sequence[float], Sequence[Sequence[float]]]
"""A float32 / float64 array, or a (nested) sequence of numbers. Other dtypes raise ``DtypeError``."""

class Planner:
    """The planner of a weights file, with the sampler settings, limits and benchmark
    environment the file records: what ``cargo xtask sample`` plans with."""

    @staticmethod
    def from_weights(
        path: Union[str, os.PathLike[str]],
        *,
        solver: Union[None, str, dict[str, Any]] = None,
        guidance: Union[None, bool, str, dict[str, Any]] = None,
        tracking: Optional[float] = None,
        seed: int = 0,
        bench: Optional[Literal["rpm", "lasa", "kinova"]] = None,
    ) -> "Planner":
        """Loads a weights file with its recorded settings; keyword arguments replace one each.

        - ``solver``: dict or JSON text, e.g. ``{"solver": "rk4", "steps": 50}`` (the drift form
          becomes the SDE for a stochastic solver, else the probability flow).
        - ``guidance``: ``"off"`` / ``False``, or a dict / JSON text with ``start``, ``strength``,
          ``clearance``, ``smoothing``, ``iterations`` (optionally ``stride``).
        - ``tracking``: beta of the state-tracking projection (0: positions alone).
        - ``seed``: the noise seed ``plan`` uses when given none.
        - ``bench``: for a file that records no benchmark.

        Raises ``WeightsNotFoundError`` (a ``FileNotFoundError``) for a missing file,
        ``NetError`` for one that is not a weights file, ``ArgumentError`` /
        ``InvalidSettingError`` for bad overrides.
        """
    def plan(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        n: int = 25,
        seed: Optional[int] = None,
        shape: Optional[int] = None,
    ) -> "Plan":
        """Plans ``n`` motions from ``start`` to ``goal`` (physical units, shape ``(d,)``) with
        noise from ``seed`` (default: the planner's). ``shape`` is LASA's shape id. The GIL is
        released while it plans.

        Raises ``ShapeError`` / ``DtypeError`` / ``NonFiniteError`` naming the argument,
        ``InvalidEndpointError`` for a start or goal outside the bounds or in collision.
        """
    @property
    def bench(self) -> Literal["rpm", "lasa", "kinova"]:
        """The benchmark whose environment judges the plans."""
    @property
    def weights(self) -> str:
        """The weights file."""
    @property
    def seed(self) -> int:
        """The seed ``plan`` uses when given none."""
    @property
    def dof(self) -> int:
        """Degrees of freedom ``d``."""
    @property
    def horizon(self) -> int:
        """Horizon ``L``."""
    @property
    def num_classes(self) -> int:
        """Task classes (LASA shapes), 0 when the model is not class-conditioned."""
    @property
    def settings(self) -> dict[str, Any]:
        """The sampler settings in force (the JSON of ``SamplerSettings``)."""
    @property
    def normaliser(self) -> "Normaliser":
        """The data normaliser (physical <-> normalised units)."""
    @property
    def environment(self) -> "Environment":
        """The benchmark's collision checker, physical units."""

class Plan:
    """The samples of one task and what became of them, physical units."""

    motions: npt.NDArray[np.float32]
    """Final motions ``[n, L, 3d]``: projected, repaired where a sample still collided."""
    projected: npt.NDArray[np.float32]
    """Motions after the dynamic-limit projection, before any repair, ``[n, L, 3d]``."""
    raw: npt.NDArray[np.float32]
    """Motions as integrated, endpoints set to the task, ``[n, L, 3d]``."""
    verdicts: dict[str, npt.NDArray[Any]]
    """Verdicts on ``motions``: ``collision_free``, ``within_limits``, ``success`` (bool
    ``(n,)``), ``goal_error``, ``start_error`` (float64 ``(n,)``, normalised units)."""
    projected_verdicts: dict[str, npt.NDArray[Any]]
    """Verdicts on ``projected``."""
    raw_verdicts: dict[str, npt.NDArray[Any]]
    """Verdicts on ``raw``."""
    feasible: npt.NDArray[np.bool_]
    """``verdicts["success"]``, ``(n,)``."""
    repaired: npt.NDArray[np.bool_]
    """Whether the repair replaced each sample, ``(n,)``."""
    repair_errors: list[Optional[str]]
    """Per sample, why its repair failed (``None``: not needed, not tried, or it succeeded)."""
    projection_errors: list[Optional[str]]
    """Per sample, why its projection failed (``None``: projected, or projection off)."""
    timing: dict[str, float]
    """Stage times (s): ``integrate_s``, ``project_s``, ``repair_s``, ``total_s``."""
    field_evaluations: int
    """Field-network passes."""
    score_evaluations: int
    """Score-network passes."""
    seed: int
    """The noise seed."""
    duration_s: float
    """Duration ``T`` of each motion (s); the time axis is ``linspace(0, T, L)``."""
    @property
    def successes(self) -> int:
        """Number of feasible final motions."""

class Environment:
    """A benchmark world's collision checker in physical units. Configurations are ``(d,)`` or
    batches ``(m, d)``; trajectories are positions ``(L, d)`` or motions ``(L, 3d)``, or batches
    ``(n, L, .)`` of either."""

    @staticmethod
    def point_mass(name: str = "EnvDense2D") -> "Environment":
        """A RobotPointMass world: ``EnvDense2D``, ``EnvSimple2D`` or ``EnvNarrowPassageDense2D``."""
    @staticmethod
    def kinova() -> "Environment":
        """The Kinova Gen3 in front of the benchmark's shelf, joint space (rad)."""
    @staticmethod
    def bounds(lower: ArrayLike, upper: ArrayLike) -> "Environment":
        """A box without obstacles (LASA's world)."""
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    @property
    def margin(self) -> float:
        """Collision margin: free means signed distance above it."""
    @overload
    def signed_distance(self, q: Sequence[float]) -> float: ...
    @overload
    def signed_distance(self, q: ArrayLike) -> Union[float, npt.NDArray[np.float64]]: ...
    def signed_distance(self, q: ArrayLike) -> Union[float, npt.NDArray[np.float64]]:
        """Signed distance to the nearest obstacle (negative inside, ``inf`` without obstacles)."""
    def signed_distance_gradient(
        self, q: ArrayLike
    ) -> tuple[Union[float, npt.NDArray[np.float64]], npt.NDArray[np.float64]]:
        """The signed distance and its gradient: ``(float, (d,))`` or ``((m,), (m, d))``."""
    def is_free(self, q: ArrayLike) -> Union[bool, npt.NDArray[np.bool_]]:
        """Inside the bounds and clear of the obstacles by more than the margin."""
    def first_collision(self, trajectory: ArrayLike) -> Union[Optional[int], list[Optional[int]]]:
        """Index of the first segment in collision (every waypoint and 5 points inside each
        segment are checked), ``None`` when free; a list for a batch."""
    def is_collision_free(self, trajectory: ArrayLike) -> Union[bool, npt.NDArray[np.bool_]]:
        """Whether the trajectory check passes."""
    def cost(self, trajectory: ArrayLike, clearance: float = 0.0) -> Union[float, npt.NDArray[np.float64]]:
        """Clearance cost ``sum_l 1/2 (margin + clearance - phi(q_l))_+^2``."""
    def cost_gradient(
        self, trajectory: ArrayLike, clearance: float = 0.0
    ) -> tuple[Union[float, npt.NDArray[np.float64]], npt.NDArray[np.float64]]:
        """The cost and its gradient with respect to the positions: ``(float, (L, d))`` or
        ``((n,), (n, L, d))``."""

class Normaliser:
    """Physical <-> normalised units: ``q~ = (q - c)/r``, time ``u = t/T``."""

    def __init__(self, center: ArrayLike, radius: ArrayLike, duration: float) -> None: ...
    @property
    def center(self) -> npt.NDArray[np.float64]: ...
    @property
    def radius(self) -> npt.NDArray[np.float64]: ...
    @property
    def duration(self) -> float: ...
    @property
    def dof(self) -> int: ...
    def normalise(self, motions: ArrayLike) -> npt.NDArray[np.float32]:
        """Physical motions ``[n, L, 3d]`` or ``[L, 3d]`` in normalised units."""
    def denormalise(self, motions: ArrayLike) -> npt.NDArray[np.float32]:
        """Normalised motions in physical units."""

def mmd(generated: ArrayLike, experts: ArrayLike, normaliser: Optional[Normaliser] = None) -> float:
    """Maximum mean discrepancy (biased, Gaussian kernels 0.01 ... 100) between two sets of
    motions ``[n, L, 3d]`` of one task, over their positions; normalised units unless a
    ``normaliser`` is given."""

def jerkiness(motions: ArrayLike, normaliser: Optional[Normaliser] = None) -> Union[float, npt.NDArray[np.float64]]:
    """Trajectory jerkiness ``TJ = int_0^1 |q''(u)|^2 du`` per motion (a float for ``[L, 3d]``)."""

def energy(motions: ArrayLike, normaliser: Optional[Normaliser] = None) -> Union[float, npt.NDArray[np.float64]]:
    """Energy ``EC = int_0^1 |q'(u)|^2 du`` per motion (a float for ``[L, 3d]``)."""

class Gen3:
    """The Kinova Gen3 7-DoF (rad, m); poses are 4 x 4 homogeneous matrices in the base frame."""

    def __init__(self) -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower_limits(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper_limits(self) -> npt.NDArray[np.float64]: ...
    @property
    def velocity_limits(self) -> npt.NDArray[np.float64]: ...
    @property
    def home(self) -> npt.NDArray[np.float64]: ...
    def fk(self, q: ArrayLike) -> npt.NDArray[np.float64]:
        """End-effector pose at ``q`` ``(7,)``, ``(4, 4)``."""
    def link_poses(self, q: ArrayLike) -> npt.NDArray[np.float64]:
        """Every link frame's pose, root first, ``(links, 4, 4)``."""
    def jacobian(self, q: ArrayLike) -> npt.NDArray[np.float64]:
        """Geometric Jacobian of the end effector ``(6, 7)``, linear rows first."""
    def ik(
        self,
        target: ArrayLike,
        initial: Optional[ArrayLike] = None,
        *,
        seed: int = 0,
        max_seeds: int = 30,
        position_tolerance: float = 1e-4,
        rotation_tolerance: float = 1e-3,
    ) -> dict[str, Any]:
        """Damped-least-squares IK with restarts: ``q``, ``position_error``, ``rotation_error``,
        ``iterations``, ``seeds_tried``. Raises ``KinematicsError`` when unreachable."""

def ros_joint_trajectory(
    motion: ArrayLike,
    duration: float,
    joint_names: Optional[Sequence[str]] = None,
    frame_id: str = "base_link",
) -> dict[str, Any]:
    """A ROS 2 ``trajectory_msgs/JointTrajectory`` of one physical joint motion ``(L, 3d)`` as a
    dict (``header``, ``joint_names``, ``points``); the Gen3's joint names by default."""

class XflowmpError(Exception):
    """Base of every exception of xflowmp."""
class ArgumentError(XflowmpError, ValueError):
    """An argument value the call cannot use; the message names it."""
class ShapeError(ArgumentError):
    """An array of the wrong shape."""
class DtypeError(XflowmpError, TypeError):
    """An array of the wrong dtype."""
class NonFiniteError(ArgumentError):
    """NaN or an infinity in an argument."""
class InvalidTaskError(XflowmpError, ValueError): ...
class InvalidEndpointError(XflowmpError, ValueError): ...
class SettingsError(XflowmpError, ValueError): ...
class BadRecordError(SettingsError):
    """A JSON record of the weights file (sampler settings, limits) does not parse."""
class DimensionMismatchError(SettingsError): ...
class NoSamplesError(SettingsError): ...
class SplineProjectionOfGridModelError(SettingsError): ...
class SdeNeedsStochasticSolverError(SettingsError): ...
class StochasticSolverNeedsSdeError(SettingsError): ...
class NoScoreNetworkError(SettingsError): ...
class VelocityLimitsError(SettingsError): ...
class InvalidSettingError(XflowmpError, ValueError): ...
class WorldError(XflowmpError): ...
class BridgeError(XflowmpError): ...
class NetError(XflowmpError): ...
class WeightsNotFoundError(NetError, FileNotFoundError): ...
class IntegrateError(XflowmpError): ...
class LimitsError(XflowmpError): ...
class MotionError(XflowmpError): ...
class EvalError(XflowmpError): ...
class KinematicsError(XflowmpError): ...

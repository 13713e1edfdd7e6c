"""Pink, a weighted-QP differential IK on pinocchio, as a peer controller for the benchmark.

The motions of :mod:`sotseq.simulation.generators` come from this project's own solvers. This
module drives a robot with `pink <https://github.com/stephane-caron/pink>`_ (PyPI ``pin-pink``,
Caron et al.): its own task classes, its own limits and a QP solver through qpsolvers, so that
the benchmark holds motions of a controller we did not write. At every step pink solves::

    Δq = argmin ½ Σᵢ ‖Wᵢ (Jᵢ Δq + αᵢ eᵢ)‖² + ½ δ ‖Δq‖²
         subject to   J_c Δq = −α_c e_c                      (hard contacts, pink ``constraints``)
                      q ⊖ q_min ≤ Δq / γ ≤ q_max ⊖ q      (``ConfigurationLimit``, γ = 0.5)
                      |Δq| ≤ dt v_max                      (``VelocityLimit``)

with Wᵢ = diag(costᵢ) and Jᵢ = ∂eᵢ/∂q, and integrates q ← q ⊕ Δq at the control period dt
(200 Hz in the scenarios). Pink's gain α ∈ (0, 1] is per step: with q̇ = Δq/dt the cost is
dt² Σᵢ ‖Wᵢ(Jᵢq̇ + λᵢeᵢ)‖² with λᵢ = αᵢ/dt [1/s], so a truth record's ``gain`` is λ = α/dt and its
``weight`` is cost² (the wᵢ of the stationarity condition Σᵢ wᵢJᵢᵀ(Jᵢq̇ + λᵢeᵢ) + δ'q̇ = 0 that a
weighted-task identifier fits; issue 13). A lone linear task decays per sample as (1 − α)ᵏ,
i.e. e^{−λ' t} with λ' = −ln(1 − α)/dt (``decay_rate``; 1 % above λ at α = 0.02).

Candidate tasks become pink tasks by kind (:func:`PinkController.build_task`):

``frame_position``
    ``FrameTask`` with orientation cost 0, to the pose (R₀, p*) where R₀ is the frame's
    orientation when the phase starts. Pink's error is the body-frame log₆(T_b⁻¹T*): with zero
    orientation cost only its translation part counts, which is not p − p* (it is
    V⁻¹(θ)Rᵀ(p* − p) with the rotation error θ coupled in), so the hand path bows and the
    wrist turns. The record keeps the target orientation (``target_rotation``).
``frame_orientation``, ``frame_pose``
    ``FrameTask`` with position cost 0, or both costs (the soles).
``com``
    ``ComTask``, cost (c, c, c), or (c, c, 0) for a horizontal candidate (height left free).
``gaze``
    :class:`PinkGazeTask` (made by :func:`gaze_task_class`), a pink ``Task`` subclass: the
    head frame's x axis turned towards a point.
``posture``
    ``PostureTask`` toward a reference configuration (the low-weight regulariser), cost c on
    the candidate's joints and 0 on the others.

Joints the robot locks (Talos's grippers) are removed from pink's model with pinocchio's
``buildReducedModel`` at their start values, as pink users do: otherwise ``ComTask`` moves the
grippers, which start at their limit, and daqp's feasibility tolerance (1e-6) lets them creep
past it until pink's safety break (``NotWithinConfigurationLimits``) stops the controller; if
that happens anyway, the remaining frames hold still and are flagged ``saturated``.

Held entries (the soles) are pink's hard equality ``constraints`` by default, or high-cost
tasks (``hard_contacts=False``). pink, qpsolvers and the solver are imported when a controller
is made: they are optional (the ``test`` extras), and missing ones raise
:class:`~sotseq.errors.OptionalDependencyError`.

Joint limits are pink's own inequalities; a frame is flagged in
:attr:`~sotseq.simulation.generators.GeneratedSimulation.saturated` when pink's configuration
limit is active or a joint comes within :data:`~sotseq.simulation.controller.LIMIT_MARGIN` of
its limit (the test of the other generators), and in ``velocity_saturated`` when a velocity
limit is active, so scenarios can reject the draw.
"""

from __future__ import annotations

import functools
import importlib
import logging
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.errors import ControllerError, OptionalDependencyError
from sotseq.robots.model import RobotModel
from sotseq.simulation.generators import GeneratedSimulation, Phase, _Active, _PhasedController
from sotseq.tasks import (
    ComTask,
    FrameOrientationTask,
    FramePoseTask,
    FramePositionTask,
    GazeTask,
    PostureTask,
    Task,
)

logger = logging.getLogger(__name__)

DEFAULT_SOLVER = "daqp"
DAMPING = 1e-12  # pink's default Tikhonov weight δ [cost²]
CONTACT_COST = 100.0  # [cost/m], [cost/rad] of held entries when they are costs, not constraints
ACTIVE_TOLERANCE = 1e-9  # slack [rad per step] below which a limit inequality counts as active
GAZE_AXIS = np.array([1.0, 0.0, 0.0])  # the gaze frame's optical axis, as in sotseq's GazeTask
_MIN_DISTANCE = 1e-6  # [m] a gaze target closer to the frame origin than this is degenerate

SUPPORTED_KINDS = ("frame_position", "frame_orientation", "frame_pose", "com", "gaze", "posture")


def require_pink(solver: str = DEFAULT_SOLVER) -> ModuleType:
    """The ``pink`` module, with ``qpsolvers`` able to use ``solver``.

    Raises:
        OptionalDependencyError: pin-pink or qpsolvers is not installed, or qpsolvers does not
            find the solver's package.
    """
    feature = "the pink peer controller"
    try:
        pink = importlib.import_module("pink")
        importlib.import_module("pink.tasks")
        qpsolvers = importlib.import_module("qpsolvers")
    except ImportError as exc:
        package = "qpsolvers" if getattr(exc, "name", "") == "qpsolvers" else "pin-pink"
        raise OptionalDependencyError(package, feature, str(exc)) from exc
    available = list(qpsolvers.available_solvers)
    if solver not in available:
        raise OptionalDependencyError(
            solver, feature, f"qpsolvers finds no solver {solver!r}; available: {available}"
        )
    return pink


def axis_gaze_error(
    placement: pin.SE3, local_jacobian: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Error ``(3,)`` and Jacobian ``(3, nv)`` of a frame's x axis turned towards a point.

    With (o, R) the frame's placement, a = R x̂ its axis in the world and u = r/‖r‖ the unit
    direction of r = p* − o towards the target ``target`` p* ``(3,)`` [m]::

        e = a − u                       (zero when the axis points at p*; rank 2)

    With the frame's LOCAL velocity (v, ω) = J q̇ (``local_jacobian`` ``(6, nv)``, linear rows
    first): Ṙ = R[ω]ₓ gives ȧ = R(ω × x̂) = −R[x̂]ₓ ω, and ȯ = R v gives
    u̇ = (I − uuᵀ) ṙ / ‖r‖ = −(I − uuᵀ) R v / ‖r‖, hence::

        J = ∂e/∂q = −R [x̂]ₓ J_ω + (I − uuᵀ) R J_v / ‖r‖

    This is a 3-D axis alignment, not sotseq's image-plane gaze error
    (:class:`~sotseq.tasks.GazeTask`); both vanish at the same configurations.
    """
    rotation = placement.rotation
    offset = np.asarray(target, dtype=float) - placement.translation
    distance = max(float(np.linalg.norm(offset)), _MIN_DISTANCE)
    direction = offset / distance
    error = rotation @ GAZE_AXIS - direction
    tangent = (np.eye(3) - np.outer(direction, direction)) / distance
    jacobian = (
        -rotation @ pin.skew(GAZE_AXIS) @ local_jacobian[3:]
        + tangent @ rotation @ local_jacobian[:3]
    )
    return error, jacobian


@functools.cache
def gaze_task_class() -> type:
    """``PinkGazeTask``, a subclass of ``pink.tasks.Task`` (made once pink is imported).

    ``PinkGazeTask(frame, cost, gain=1.0, lm_damping=0.0)``; ``set_target(point)`` sets p*
    ``(3,)`` [m]; error and Jacobian are those of :func:`axis_gaze_error`.
    """
    pink = require_pink()

    class PinkGazeTask(pink.tasks.Task):  # type: ignore[name-defined]
        """Turn a frame's x axis towards a point (error and Jacobian: :func:`axis_gaze_error`)."""

        def __init__(
            self, frame: str, cost: float, gain: float = 1.0, lm_damping: float = 0.0
        ) -> None:
            super().__init__(cost=float(cost), gain=gain, lm_damping=lm_damping)
            self.frame = frame
            self.target_point: np.ndarray | None = None

        def set_target(self, point: np.ndarray) -> None:
            self.target_point = np.array(point, dtype=float)

        def _terms(self, configuration: Any) -> tuple[np.ndarray, np.ndarray]:
            if self.target_point is None:
                raise pink.exceptions.TargetNotSet(f"no gaze target set for '{self.frame}'")
            placement = configuration.get_transform_frame_to_world(self.frame)
            local = configuration.get_frame_jacobian(self.frame)
            return axis_gaze_error(placement, local, self.target_point)

        def compute_error(self, configuration: Any) -> np.ndarray:
            return self._terms(configuration)[0]

        def compute_jacobian(self, configuration: Any) -> np.ndarray:
            return self._terms(configuration)[1]

        def __repr__(self) -> str:
            return (
                f"PinkGazeTask(frame={self.frame}, cost={self.cost}, gain={self.gain}, "
                f"lm_damping={self.lm_damping})"
            )

    return PinkGazeTask


@dataclass(frozen=True)
class PinkEntry:
    """A candidate task run as a pink task.

    Attributes:
        task: the candidate (a kind of :data:`SUPPORTED_KINDS`), which names the truth record.
        gain: λ [1/s]; pink's per-step gain is α = λ·dt (must be ≤ 1).
        cost: pink's cost [cost/m] or [cost/rad] (for ``frame_pose``, the position cost);
            ignored for held entries that are hard constraints.
        target: s* ``(target_dim,)`` in the candidate's terms; None holds the feature where it is
            when the phase starts (not for gaze).
        held: a contact: pink's hard equality constraint (or a high-cost task).
        orientation_cost: ``frame_pose`` only: [cost/rad]; None uses ``cost``.
        lm_damping: pink's Levenberg–Marquardt damping of the task (pink's default 0).
    """

    task: Task
    gain: float
    cost: float = 1.0
    target: np.ndarray | None = None
    held: bool = False
    orientation_cost: float | None = None
    lm_damping: float = 0.0

    def __post_init__(self) -> None:
        name = self.task.name
        if self.task.kind not in SUPPORTED_KINDS:
            raise ControllerError(
                f"task {name!r}: pink runs kinds {', '.join(SUPPORTED_KINDS)}, "
                f"not {self.task.kind!r}"
            )
        for what, value in (("gain", self.gain), ("cost", self.cost)):
            if not np.isfinite(value) or value <= 0:
                raise ControllerError(f"task {name!r}: {what} must be > 0, got {value}")
        if self.orientation_cost is not None and not (
            np.isfinite(self.orientation_cost) and self.orientation_cost >= 0
        ):
            raise ControllerError(f"task {name!r}: orientation_cost must be ≥ 0")
        if not np.isfinite(self.lm_damping) or self.lm_damping < 0:
            raise ControllerError(f"task {name!r}: lm_damping must be ≥ 0")
        if self.target is None:
            if not self.task.holdable:
                raise ControllerError(f"task {name!r} ({self.task.kind}) needs a target")
            return
        target = np.asarray(self.target, dtype=float)
        if target.shape != (self.task.target_dim,) or not np.all(np.isfinite(target)):
            raise ControllerError(
                f"task {name!r}: target must be {self.task.target_dim} finite values, "
                f"got shape {target.shape}"
            )
        object.__setattr__(self, "target", target)


@dataclass
class _Built:
    """The pink tasks (soft) and constraints (hard contacts) of the phase being simulated."""

    active: _Active
    tasks: list[Any]
    constraints: list[Any]


class PinkController(_PhasedController):
    """Simulates phases of :class:`PinkEntry` with ``pink.solve_ik`` (one QP per sample).

    Args:
        robot: the robot. Pink gets its own copy of the pinocchio model (pink attaches its
            limits to the model object), without the robot's locked joints.
        solver: the qpsolvers backend.
        damping: δ, pink's Tikhonov regularisation [cost²].
        hard_contacts: held entries as pink's equality constraints; False makes them tasks of
            cost :data:`CONTACT_COST`.

    Raises:
        OptionalDependencyError: pink or the solver is missing.
    """

    controller = "pink"
    entry_types = (PinkEntry,)

    def __init__(
        self,
        robot: RobotModel,
        solver: str = DEFAULT_SOLVER,
        damping: float = DAMPING,
        hard_contacts: bool = True,
    ) -> None:
        if not np.isfinite(damping) or damping < 0:
            raise ControllerError(f"damping must be ≥ 0, got {damping}")
        self._pink = require_pink(solver)
        super().__init__(robot, substeps=1)
        self.solver = solver
        self.damping = damping
        self.hard_contacts = hard_contacts
        self._locked_ids = [robot.model.getJointId(n) for n in robot.locked_joints]
        self.model, self.configuration = self._pink_model(robot.reference_posture)
        self._built: _Built | None = None
        self._records: dict[tuple[int, int], dict[str, Any]] = {}
        self._stopped = False

    def _pink_model(self, q0: np.ndarray) -> tuple[pin.Model, Any]:
        """Pink's model (the locked joints removed at their values in ``q0``) and configuration.

        Pink attaches its limits to the model object, so it gets its own (reduced) copy. The
        maps ``_q_index`` ``(nq_pink,)`` and ``_v_index`` ``(nv_pink,)`` give the coordinates of
        the full model that pink's coordinates are.
        """
        full = self.robot.model
        if self._locked_ids:
            model = pin.buildReducedModel(full, self._locked_ids, q0)
        else:
            model = pin.Model(full)
        q_index: list[int] = []
        v_index: list[int] = []
        for joint_id in range(1, model.njoints):
            joint = model.joints[joint_id]
            source = full.joints[full.getJointId(model.names[joint_id])]
            q_index.extend(range(source.idx_q, source.idx_q + joint.nq))
            v_index.extend(range(source.idx_v, source.idx_v + joint.nv))
        self._q_index, self._v_index = np.array(q_index), np.array(v_index)
        self._v_position = {int(v): i for i, v in enumerate(v_index)}
        configuration = self._pink.Configuration(model, model.createData(), q0[self._q_index])
        return model, configuration

    # ------------------------------------------------------------------ tasks
    def build_task(
        self, entry: PinkEntry, target: np.ndarray, alpha: float, configuration: Any
    ) -> tuple[Any, dict[str, Any]]:
        """The pink task of ``entry`` toward ``target`` (candidate terms), and its record fields.

        ``configuration`` is pink's at the phase start (for the parts of a target the candidate
        does not fix: a position-only hand keeps its orientation, a horizontal CoM its height).
        """
        tasks = self._pink.tasks
        task = entry.task
        held_cost = CONTACT_COST if entry.held and not self.hard_contacts else None
        cost = held_cost or entry.cost
        fields: dict[str, Any] = {"pink_gain": alpha, "lm_damping": entry.lm_damping}
        if isinstance(task, FramePositionTask | FrameOrientationTask | FramePoseTask):
            now = configuration.get_transform_frame_to_world(task.frame)
            position, rotation = np.array(now.translation), np.array(now.rotation)
            position_cost, orientation_cost = cost, 0.0
            if isinstance(task, FramePositionTask):
                position = target
            elif isinstance(task, FrameOrientationTask):
                rotation = task.chart.reference @ pin.exp3(target)
                position_cost, orientation_cost = 0.0, cost
            else:
                position, rotation = target[:3], task.chart.reference @ pin.exp3(target[3:])
                orientation_cost = held_cost or (
                    entry.cost if entry.orientation_cost is None else entry.orientation_cost
                )
            pink_task = tasks.FrameTask(
                task.frame,
                position_cost=float(position_cost),
                orientation_cost=float(orientation_cost),
                lm_damping=entry.lm_damping,
                gain=alpha,
            )
            pink_task.set_target(pin.SE3(rotation, np.asarray(position, dtype=float)))
            fields.update(
                pink_task="FrameTask",
                position_cost=float(position_cost),
                orientation_cost=float(orientation_cost),
                target_rotation=[[float(x) for x in row] for row in rotation],
                error_convention="body-frame log6(T_frame^-1 T_target)",
            )
        elif isinstance(task, ComTask):
            com_costs = [cost, cost, 0.0 if task.horizontal else cost]
            pink_task = tasks.ComTask(cost=com_costs, lm_damping=entry.lm_damping, gain=alpha)
            com = pin.centerOfMass(configuration.model, configuration.data, configuration.q)
            goal = np.array(com)
            goal[: task.dim] = target
            pink_task.set_target(goal)
            fields.update(pink_task="ComTask", cost_vector=[float(c) for c in com_costs])
            fields["error_convention"] = "world com - target"
        elif isinstance(task, GazeTask):
            pink_task = gaze_task_class()(task.frame, cost, gain=alpha, lm_damping=entry.lm_damping)
            pink_task.set_target(target)
            fields.update(pink_task="PinkGazeTask", error_convention="world axis - unit direction")
        elif isinstance(task, PostureTask):
            root_nv = self.robot.root_nv
            costs = np.zeros(self.model.nv - root_nv)
            for idx_v in task.idx_v:  # the locked joints are not in pink's model
                if int(idx_v) in self._v_position:
                    costs[self._v_position[int(idx_v)] - root_nv] = cost
            pink_task = tasks.PostureTask(cost=1.0, lm_damping=entry.lm_damping, gain=alpha)
            pink_task.cost = costs  # pink's Task takes vectors; PostureTask's __init__ a float
            reference = np.array(self.robot.reference_posture, dtype=float)
            reference[task.idx_q] = target
            pink_task.set_target(reference[self._q_index])
            fields.update(pink_task="PostureTask", error_convention="q - q_ref")
        else:  # PinkEntry admits no other kind
            raise ControllerError(f"pink cannot run {task!r}")
        fields["cost"] = float(cost)
        fields["weight"] = None if entry.held and self.hard_contacts else float(cost) ** 2
        if entry.held:
            fields["contact"] = "constraint" if self.hard_contacts else "cost"
        return pink_task, fields

    def _build(self, active: _Active, dt: float) -> _Built:
        tasks: list[Any] = []
        constraints: list[Any] = []
        entries: tuple[PinkEntry, ...] = active.phase.entries  # type: ignore[assignment]
        for entry, target in zip(entries, active.targets, strict=True):
            alpha = entry.gain * dt
            if alpha > 1.0:
                raise ControllerError(
                    f"task {entry.task.name!r}: gain {entry.gain} 1/s is above 1/dt = {1 / dt:g}"
                )
            pink_task, fields = self.build_task(entry, target, alpha, self.configuration)
            fields["decay_rate"] = float(-np.log1p(-alpha) / dt) if alpha < 1 else float("inf")
            self._records[(id(active.phase), id(entry))] = fields
            (constraints if entry.held and self.hard_contacts else tasks).append(pink_task)
        return _Built(active, tasks, constraints)

    # ------------------------------------------------------------------ simulation
    def simulate(
        self,
        phases: list[Phase],
        duration: float,
        dt: float,
        q0: np.ndarray | None = None,
        contacts: tuple[str, ...] = (),
    ) -> GeneratedSimulation:
        """Run the phases with pink from ``q0`` over ``duration`` [s], one QP every ``dt`` [s].

        Raises:
            ControllerError: pink finds no solution, or ``q0`` is outside the joint limits.
        """
        self._records.clear()
        self._built = None
        self._stopped = False
        start = self.robot.reference_posture if q0 is None else np.asarray(q0, dtype=float)
        self.model, self.configuration = self._pink_model(start)
        return super().simulate(phases, duration, dt, q0=q0, contacts=contacts)

    def _step(
        self, q: np.ndarray, v: np.ndarray, t: float, active: _Active, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        if self._stopped:  # pink's safety break stopped the controller: hold still, flagged
            return q, np.zeros_like(v), True, False
        configuration = self.configuration
        configuration.update(q[self._q_index])
        if self._built is None or self._built.active is not active:
            self._built = self._build(active, h)
        try:
            velocity = self._pink.solve_ik(
                configuration,
                self._built.tasks,
                h,
                solver=self.solver,
                damping=self.damping,
                constraints=self._built.constraints or None,
            )
        except self._pink.exceptions.NotWithinConfigurationLimits as exc:
            # the QP solver's feasibility tolerance let a joint past its limit
            logger.debug("pink stopped at t = %.3f s: %s", t, exc)
            self._stopped = True
            return q, np.zeros_like(v), True, False
        except self._pink.PinkError as exc:
            raise ControllerError(f"pink at t = {t:.3f} s: {exc}") from exc
        full = np.zeros(self.robot.nv)
        full[self._v_index] = velocity
        position_hit, velocity_hit = self.active_limits(q, velocity * h, h)
        return pin.integrate(self.robot.model, q, full * h), full, position_hit, velocity_hit

    def active_limits(
        self, q: np.ndarray, displacement: np.ndarray, dt: float
    ) -> tuple[bool, bool]:
        """(position, velocity): whether a limit of pink's is active for pink's step Δq.

        ``q`` ``(nq,)`` is the full configuration, ``displacement`` ``(nv_pink,)`` pink's Δq. A
        position limit also counts when Δq brings a joint within ``LIMIT_MARGIN`` of it.
        """
        full = np.zeros(self.robot.nv)
        full[self._v_index] = displacement
        position = bool(self.limits.crossing(q, full, self.limits.controlled).any())
        velocity = False
        for limit, is_position in (
            (self.model.configuration_limit, True),
            (self.model.velocity_limit, False),
        ):
            inequalities = limit.compute_qp_inequalities(self.configuration, dt)
            if inequalities is None:
                continue
            matrix, bound = inequalities
            active = bool(np.any(matrix @ displacement > bound - ACTIVE_TOLERANCE))
            if is_position:
                position |= active
            else:
                velocity |= active
        return position, velocity

    # ------------------------------------------------------------------ truth
    def _controller_fields(self) -> dict[str, Any]:
        return {
            "solver": self.solver,
            "damping": self.damping,
            "contacts": "constraints" if self.hard_contacts else "costs",
            "limits": ["ConfigurationLimit", "VelocityLimit"],
            "configuration_limit_gain": float(self.model.configuration_limit.config_limit_gain),
            "pink_version": str(getattr(self._pink, "__version__", "unknown")),
        }

    def _model_fields(
        self, entry: PinkEntry, phase: Phase, start: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        fields = self._records.get((id(phase), id(entry)), {})
        return entry.gain, {"model": "weighted-qp", **fields}

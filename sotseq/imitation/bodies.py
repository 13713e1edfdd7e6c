"""Bodies and target mapping: where a teacher's task target lies on an imitator's body.

A recognised target is a point (or a direction, an orientation) in the teacher's world. The
imitator stands elsewhere and is not the same size, so each target is re-expressed on its body
(issue 16), in a way :class:`TargetMapping` configures:

- **the ground frame** G of a robot at a configuration: the midpoint of its two soles, at their
  mean height, with the yaw of the soles' mean heading (the root's where a library has no
  feet). Every target is carried from the teacher's G to the imitator's.
- **hands** (the candidates a library's ``arms`` names) are expressed from their shoulder
  (``frame="shoulder"``, the default) or from G (``frame="root"``) and scaled by the ratio of
  arm lengths (shoulder–elbow plus elbow–hand, ``scale="limb"``), of statures
  (``scale="stature"``), or not at all (``scale="none"``).
- **every other point** (CoM, gaze point, a foot, a relative position) is expressed from G and
  scaled by the stature ratio unless ``scale="none"``. A stature is the CoM's height above the
  soles at the robot's stance over :data:`COM_STATURE` (a standing humanoid's CoM is at 55 %
  of its height): measured the same way on every body, where a head frame is not (G1's head
  link sits at its pelvis).
- **orientations** keep their change from the reference posture, in G: a target rotation
  vector s* (R* = R₀ exp₃(s*), :mod:`sotseq.tasks.frame_orientation_task`) becomes
  R₀ᵢᵀ Rz R₀ₜ s*, Rz the yaw between the two ground frames.
- **the posture** regulariser's reference is the imitator's own stance: joint angles do not
  transfer between bodies.

A hand target is clipped to the imitator's workspace: no farther from its shoulder, relative to
its arm's length, than the teacher's target was from the teacher's (the trunk leans into a long
reach), or than :data:`REACH_FRACTION` of the arm where the teacher stayed closer. With
``scale="limb"`` a hand target is never clipped; with the other scales it is where the mapping
would stretch the arm farther than the teacher's. A CoM target outside the support polygon
shrunk by :data:`BALANCE_MARGIN` is clipped into it. :class:`MappedTarget` says what was
clipped, by how much.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from sotseq.errors import ImitationError
from sotseq.robots.candidates import CandidateLibrary
from sotseq.robots.model import RobotModel
from sotseq.tasks import KinematicState, Task

FRAMES = ("shoulder", "root")
SCALES = ("limb", "stature", "none")
REACH_FRACTION = 0.9  # of an arm's length: a straighter arm is at its singularity
BALANCE_MARGIN = 0.02  # [m] kept between a CoM target and the support polygon's edges
FEET = ("left_foot", "right_foot")
COM_STATURE = 0.55  # CoM height over stature of a standing humanoid


@dataclass(frozen=True)
class TargetMapping:
    """How targets are carried from the teacher's body to the imitator's (see the module doc).

    Attributes:
        frame: ``shoulder`` (hand targets from the shoulder) or ``root`` (from the ground frame).
        scale: ``limb`` (hands by arm length, other points by stature), ``stature`` (all by
            stature) or ``none``.
    """

    frame: str = "shoulder"
    scale: str = "limb"

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ImitationError(f"mapping frame must be one of {', '.join(FRAMES)}")
        if self.scale not in SCALES:
            raise ImitationError(f"mapping scale must be one of {', '.join(SCALES)}")


@dataclass(frozen=True)
class Ground:
    """A robot's ground frame: origin ``(3,)`` [m] and yaw [rad] (world → G: Rz(−yaw))."""

    origin: np.ndarray
    yaw: float

    @property
    def rotation(self) -> np.ndarray:
        return rotation_z(self.yaw)

    def local(self, point: np.ndarray) -> np.ndarray:
        """A world point in G."""
        return self.rotation.T @ (np.asarray(point, dtype=float) - self.origin)

    def world(self, point: np.ndarray) -> np.ndarray:
        """A point of G in the world."""
        return self.origin + self.rotation @ np.asarray(point, dtype=float)


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Body:
    """The measures of a robot the mapping reads, at one configuration.

    Attributes:
        library: the robot's candidate library.
        ground: its ground frame at the configuration.
        stature: [m] (module doc).
        shoulders: hand candidate → shoulder joint position in G [m].
        arm_lengths: hand candidate → shoulder–elbow plus elbow–hand [m] at the reference
            posture.
        soles: foot candidate → ``(4, 2)`` corners [m] in G of its sole's contact rectangle
            (:attr:`RobotModel.sole`; empty when the robot's is unknown).
    """

    library: CandidateLibrary
    ground: Ground
    stature: float
    shoulders: dict[str, np.ndarray]
    arm_lengths: dict[str, float]
    soles: dict[str, np.ndarray] = field(repr=False)


def _joint_position(data: pin.Data, model: pin.Model, joint: str) -> np.ndarray:
    return np.array(data.oMi[model.getJointId(joint)].translation)


def _ground(library: CandidateLibrary, state: KinematicState) -> Ground:
    feet = [library[f] for f in FEET if f in library]
    if len(feet) == len(FEET):
        placements = [t.placement(state) for t in feet]  # type: ignore[attr-defined]
        origin = np.mean([p.translation for p in placements], axis=0)
        headings = np.sum([p.rotation[:, 0] for p in placements], axis=0)
    else:
        root = state.data.oMi[1]
        origin = np.array([*root.translation[:2], 0.0])
        headings = np.array(root.rotation[:, 0])
    return Ground(origin=np.array(origin), yaw=float(np.arctan2(headings[1], headings[0])))


def measure_body(library: CandidateLibrary, q: np.ndarray) -> Body:
    """The body measures of ``library.robot`` at configuration ``q``."""
    robot, model = library.robot, library.robot.model
    reference = KinematicState(robot).update(robot.reference_posture)
    standing = KinematicState(robot).update(robot.stance)
    com = pin.centerOfMass(model, standing.data, robot.stance)
    stature = float(_ground(library, standing).local(com)[2]) / COM_STATURE
    arm_lengths = {}
    for hand, joints in library.arms.items():
        shoulder = _joint_position(reference.data, model, joints["shoulder"])
        elbow = _joint_position(reference.data, model, joints["elbow"])
        wrist = library[hand].placement(reference).translation  # type: ignore[attr-defined]
        arm_lengths[hand] = float(np.linalg.norm(elbow - shoulder) + np.linalg.norm(wrist - elbow))
    state = KinematicState(robot).update(np.asarray(q, dtype=float))
    ground = _ground(library, state)
    shoulders = {
        hand: ground.local(_joint_position(state.data, model, joints["shoulder"]))
        for hand, joints in library.arms.items()
    }
    return Body(
        library=library,
        ground=ground,
        stature=stature,
        shoulders=shoulders,
        arm_lengths=arm_lengths,
        soles=_sole_corners(library, state, ground),
    )


def _sole_rectangle(robot: RobotModel) -> np.ndarray | None:
    """The corners ``(4, 3)`` [m] of a sole's contact rectangle in its frame (None: unknown)."""
    if robot.sole is None:
        return None
    back, front, right, left = robot.sole
    return np.array([[x, y, 0.0] for x in (back, front) for y in (right, left)])


def _placed(rectangle: np.ndarray, placement: pin.SE3) -> np.ndarray:
    """The rectangle's corners in the world ``(4, 3)`` with its sole frame at ``placement``."""
    return placement.translation + rectangle @ np.asarray(placement.rotation).T


def _sole_corners(
    library: CandidateLibrary, state: KinematicState, ground: Ground
) -> dict[str, np.ndarray]:
    rectangle = _sole_rectangle(library.robot)
    if rectangle is None:
        return {}
    return {
        foot: np.array(
            [ground.local(p)[:2] for p in _placed(rectangle, library[foot].placement(state))]  # type: ignore[attr-defined]
        )
        for foot in FEET
        if foot in library
    }


GROUND_TOLERANCE = 0.005  # [m] a sole this close to its starting height still bears weight


def balance_margins(library: CandidateLibrary, q: np.ndarray) -> np.ndarray | None:
    """Signed distance [m] of the CoM's ground projection inside the support polygon, per
    configuration of ``q`` ``(T, nq)`` (negative: outside). The support is the soles still
    within :data:`GROUND_TOLERANCE` of their height at ``q[0]`` (a lifted foot bears nothing).
    None when the robot's sole geometry or feet are unknown."""
    robot = library.robot
    rectangle = _sole_rectangle(robot)
    if rectangle is None or not all(f in library for f in FEET):
        return None
    state = KinematicState(robot)
    feet = [library[f] for f in FEET]
    margins = np.empty(len(q))
    heights: list[float] = []
    for k, configuration in enumerate(q):
        state.update(configuration)
        placements = [f.placement(state) for f in feet]  # type: ignore[attr-defined]
        if not heights:
            heights = [float(p.translation[2]) for p in placements]
        support = [
            _placed(rectangle, p)[:, :2]
            for p, height in zip(placements, heights, strict=True)
            if abs(float(p.translation[2]) - height) <= GROUND_TOLERANCE
        ]
        if not support:
            margins[k] = -np.inf
            continue
        com = pin.centerOfMass(robot.model, state.data, configuration)
        polygon = support_polygon(np.concatenate(support))
        margins[k] = polygon_distance(polygon, com[:2])[0]
    return margins


def support_polygon(soles: np.ndarray) -> np.ndarray:
    """The convex hull ``(k, 2)`` (counter-clockwise) of the sole corners."""
    points = sorted(map(tuple, np.asarray(soles, dtype=float)))
    if len(points) < 3:
        return np.array(points).reshape(-1, 2)

    def half(sequence: list[tuple[float, float]]) -> list[tuple[float, float]]:
        hull: list[tuple[float, float]] = []
        for p in sequence:
            while len(hull) >= 2 and _cross(hull[-2], hull[-1], p) <= 0:
                hull.pop()
            hull.append(p)
        return hull

    lower, upper = half(points), half(points[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def polygon_distance(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points ``(n, 2)`` inside a convex CCW polygon: positive inside
    (the distance to the nearest edge line), negative outside."""
    points = np.atleast_2d(points)
    start, end = polygon, np.roll(polygon, -1, axis=0)
    edge = end - start
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1)  # inward for CCW
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return np.min(np.einsum("nkd,kd->nk", points[:, None, :] - start[None], normal), axis=1)


@dataclass(frozen=True)
class MappedTarget:
    """A target carried to the imitator.

    Attributes:
        target: s* on the imitator, in its candidate's coordinates.
        clipped: [m] how far the mapped target was moved into the workspace (0: not clipped).
        note: how it was mapped, or why it was clipped.
        scale: the factor lengths about the target are carried by (the arm or stature ratio;
            1 for orientations and postures): a teacher that stopped e short of its target
            is imitated by an imitator that stops scale · e short.
    """

    target: np.ndarray
    clipped: float = 0.0
    note: str = ""
    scale: float = 1.0


class BodyMap:
    """Carries targets from a teacher's :class:`Body` to an imitator's (module doc)."""

    def __init__(self, teacher: Body, imitator: Body, mapping: TargetMapping) -> None:
        self.teacher, self.imitator, self.mapping = teacher, imitator, mapping
        self.stature_ratio = 1.0 if mapping.scale == "none" else imitator.stature / teacher.stature
        self._yaw = imitator.ground.yaw - teacher.ground.yaw

    def _point(self, point: np.ndarray) -> np.ndarray:
        """A teacher world point → an imitator world point, from G scaled by stature."""
        local = self.teacher.ground.local(point) * self.stature_ratio
        return self.imitator.ground.world(local)

    def _hand(self, name: str, point: np.ndarray) -> MappedTarget:
        teacher, imitator = self.teacher, self.imitator
        if self.mapping.frame == "root" or name not in imitator.arm_lengths:
            mapped = self._point(point)
            note = "from the ground frame, scaled by stature"
            ratio = self.stature_ratio
        else:
            ratio = {
                "limb": imitator.arm_lengths[name] / teacher.arm_lengths[name],
                "stature": self.stature_ratio,
                "none": 1.0,
            }[self.mapping.scale]
            offset = teacher.ground.local(point) - teacher.shoulders[name]
            mapped = imitator.ground.world(imitator.shoulders[name] + ratio * offset)
            note = f"from the shoulder, scaled by {ratio:.3f}"
        if name not in imitator.arm_lengths:
            return MappedTarget(mapped, note=note, scale=ratio)
        # the workspace: no farther from the shoulder, relative to the arm, than the teacher
        # reached (its trunk leans as well) or REACH_FRACTION of the arm
        shown = float(np.linalg.norm(teacher.ground.local(point) - teacher.shoulders[name]))
        fraction = max(REACH_FRACTION, shown / teacher.arm_lengths[name])
        shoulder = imitator.ground.world(imitator.shoulders[name])
        reach = fraction * imitator.arm_lengths[name]
        offset = mapped - shoulder
        distance = float(np.linalg.norm(offset))
        if distance <= reach * (1 + 1e-9):
            return MappedTarget(mapped, note=note, scale=ratio)
        clipped = shoulder + offset * (reach / distance)
        return MappedTarget(
            clipped,
            scale=ratio,
            clipped=distance - reach,
            note=f"{note}; {distance:.3f} m from the shoulder, clipped to {reach:.3f} m "
            f"({fraction:.0%} of the arm, as far as the teacher reached)",
        )

    def support(self, contacts: tuple[str, ...]) -> np.ndarray:
        """The imitator's support polygon ``(k, 2)`` in G over the soles among ``contacts``."""
        soles = [self.imitator.soles[c] for c in contacts if c in self.imitator.soles]
        return support_polygon(np.concatenate(soles)) if soles else np.zeros((0, 2))

    def _com(self, point: np.ndarray, contacts: tuple[str, ...]) -> MappedTarget:
        mapped = self._point(point)
        polygon = self.support(contacts)
        scaled = MappedTarget(
            mapped, note="from the ground frame, scaled by stature", scale=self.stature_ratio
        )
        if len(polygon) < 3:
            return scaled
        local = self.imitator.ground.local(mapped)
        inside = float(polygon_distance(polygon, local[:2])[0])
        if inside >= BALANCE_MARGIN:
            return scaled
        centre = polygon.mean(axis=0)
        # bisect along the segment to the polygon's centre for the point BALANCE_MARGIN inside
        low, high = 0.0, 1.0
        for _ in range(40):
            mid = (low + high) / 2
            candidate = local[:2] + mid * (centre - local[:2])
            if polygon_distance(polygon, candidate)[0] >= BALANCE_MARGIN:
                high = mid
            else:
                low = mid
        moved = local.copy()
        moved[:2] = local[:2] + high * (centre - local[:2])
        return MappedTarget(
            self.imitator.ground.world(moved),
            clipped=float(np.linalg.norm(moved - local)),
            note=f"CoM clipped into the support polygon ({BALANCE_MARGIN * 100:.0f} cm margin)",
            scale=self.stature_ratio,
        )

    def _orientation(
        self, teacher_task: Task, imitator_task: Task, target: np.ndarray
    ) -> np.ndarray:
        r_teacher = teacher_task.chart.reference  # type: ignore[attr-defined]
        r_imitator = imitator_task.chart.reference  # type: ignore[attr-defined]
        return r_imitator.T @ rotation_z(self._yaw) @ r_teacher @ np.asarray(target, dtype=float)

    def map(self, name: str, target: np.ndarray, contacts: tuple[str, ...] = FEET) -> MappedTarget:
        """The imitator's target for the teacher's candidate ``name`` with target ``target``;
        a CoM target is kept over the soles among ``contacts``."""
        teacher_task = self.teacher.library[name]
        imitator_task = self.imitator.library[name]
        kind = imitator_task.kind
        target = np.asarray(target, dtype=float)
        if kind == "frame_position":
            if name in self.teacher.arm_lengths:
                return self._hand(name, target)
            return MappedTarget(
                self._point(target),
                note="from the ground frame, by stature",
                scale=self.stature_ratio,
            )
        if kind == "com":
            if getattr(imitator_task, "horizontal", False):
                height = self.teacher.ground.origin[2] + 0.5 * self.teacher.stature
                mapped = self._com(np.array([target[0], target[1], height]), contacts)
                return MappedTarget(mapped.target[:2], mapped.clipped, mapped.note, mapped.scale)
            return self._com(target, contacts)
        if kind == "gaze":
            return MappedTarget(self._point(target), note="gaze point from the ground frame")
        if kind == "relative_position":  # an offset in a body frame: it only scales
            return MappedTarget(
                target * self.stature_ratio, note="scaled by stature", scale=self.stature_ratio
            )
        if kind == "frame_orientation":
            return MappedTarget(
                self._orientation(teacher_task, imitator_task, target),
                note="change of orientation from the reference posture kept",
            )
        if kind == "frame_pose":
            position = self._point(target[:3])
            rotation = self._orientation(teacher_task, imitator_task, target[3:])
            return MappedTarget(
                np.concatenate([position, rotation]),
                note="pose from the ground",
                scale=self.stature_ratio,
            )
        if kind == "posture":
            return MappedTarget(
                imitator_task.feature(
                    KinematicState(self.imitator.library.robot).update(
                        self.imitator.library.robot.stance
                    )
                ),
                note="the imitator's own stance",
            )
        raise ImitationError(f"task {name!r}: no mapping for a {kind} task between robots")

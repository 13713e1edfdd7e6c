"""Robot models: locate example-robot-data's URDF/SRDF files and load them with pinocchio.

example-robot-data 6.x ships the description files only (no Python loader); they live in the
installed distribution under ``cmeel.prefix/share/example-robot-data/robots``. Set
``SOTSEQ_ROBOT_DATA`` to use another copy of that folder.

Humanoids are loaded with a free-flyer root (7 configuration coordinates: position and unit
quaternion ``x, y, z, qx, qy, qz, qw``; 6 velocity coordinates), so ``q`` is ``(nq,)`` in
pinocchio order and velocities live in the ``nv``-dimensional tangent space.
"""

from __future__ import annotations

import functools
import importlib.metadata
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from sotseq.data import DATA_DIR
from sotseq.errors import RobotDataError, UnknownFrameError, UnknownRobotError

logger = logging.getLogger(__name__)

CANDIDATES_DIR = DATA_DIR / "candidates"


@dataclass(frozen=True)
class ExtraFrame:
    """An operational frame added to a model (e.g. a gaze frame on a head without a camera).

    ``translation``: [m] and ``rpy``: [rad], placement relative to ``parent_frame``.
    """

    name: str
    parent_frame: str
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotSpec:
    """Where a known robot's files are and how to load it."""

    name: str
    urdf: str
    srdf: str | None = None
    reference: str | None = None
    extra_frames: tuple[ExtraFrame, ...] = ()
    default_contacts: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()
    description: str = ""
    reference_root: tuple[float, ...] | None = None
    sole: tuple[float, float, float, float] | None = None
    stance: tuple[tuple[str, float], ...] = ()


# The human_description URDF stands Y-up and faces +x (its left is −z). sotseq's world is Z-up,
# x forward, y left for every robot, so the human's reference posture turns its root by +90°
# about x and lifts it until the ankles are at the height of an adult's (0.07 m).
_HUMAN_ROOT = (0.0, 0.0, 0.979 + 0.07, float(np.sin(np.pi / 4)), 0.0, 0.0, float(np.cos(np.pi / 4)))

ROBOT_SPECS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec(
            name="talos",
            urdf="talos_data/robots/talos_reduced.urdf",
            srdf="talos_data/srdf/talos.srdf",
            reference="half_sitting",
            extra_frames=(ExtraFrame("gaze", "head_2_link", (0.10, 0.0, 0.10)),),
            default_contacts=("left_foot", "right_foot"),
            locked_joints=("gripper_left_joint", "gripper_right_joint"),
            description="PAL Talos, reduced model (nv = 38)",
            sole=(-0.11, 0.10, -0.069, 0.069),  # TSID's Talos contact rectangle
        ),
        RobotSpec(
            name="romeo",
            urdf="romeo_description/urdf/romeo.urdf",
            srdf="romeo_description/srdf/romeo.srdf",
            reference="half_sitting",
            default_contacts=("left_foot", "right_foot"),
            # the fingers are the hands' own: no whole-body controller moves them
            locked_joints=tuple(
                f"{side}{joint}"
                for side in "LR"
                for joint in (
                    *(f"Finger{i}{j}" for i in (2, 3) for j in (1, 2, 3)),
                    "Hand",
                    "Finger12",
                    "Finger13",
                    *(f"Thumb{i}" for i in (1, 2, 3)),
                )
            ),
            description="Aldebaran Romeo",
            sole=(-0.08, 0.12, -0.05, 0.05),  # approximate: the URDF has no contact points
        ),
        RobotSpec(
            name="g1",
            urdf="g1_description/urdf/g1_29dof_rev_1_0.urdf",
            # head_link's origin is the pelvis's in this URDF (its mesh is offset up): the
            # eyes are 0.43 m above it, below the head camera (d435_link, 0.47 m)
            extra_frames=(ExtraFrame("gaze", "head_link", (0.06, 0.0, 0.43)),),
            default_contacts=("left_foot", "right_foot"),
            description="Unitree G1, 29 DoF",
            sole=(-0.05, 0.12, -0.03, 0.03),  # the URDF's four contact spheres
            # the neutral posture has straight knees, at their limit: stand with them bent
            stance=(
                *((f"{side}_hip_pitch_joint", -0.25) for side in ("left", "right")),
                *((f"{side}_knee_joint", 0.5) for side in ("left", "right")),
                *((f"{side}_ankle_pitch_joint", -0.25) for side in ("left", "right")),
            ),
        ),
        RobotSpec(
            name="human",
            urdf="human_description/robots/human.urdf",
            extra_frames=(ExtraFrame("gaze", "middle_head", (0.10, 0.05, 0.0)),),
            default_contacts=("left_foot", "right_foot"),
            description="human_description model (standing Z-up, arms down)",
            reference_root=_HUMAN_ROOT,
            sole=(-0.05, 0.20, -0.045, 0.045),  # an adult's foot from the ankle, approximate
        ),
    )
}


def known_robots() -> list[str]:
    """Names of the robots that :func:`load_robot` accepts besides URDF paths."""
    return sorted(ROBOT_SPECS)


def robot_data_dir() -> Path:
    """The folder holding example-robot-data's ``<robot>_description`` folders."""
    override = os.environ.get("SOTSEQ_ROBOT_DATA")
    if override:
        path = Path(override)
    else:
        try:
            dist = importlib.metadata.distribution("example-robot-data")
        except importlib.metadata.PackageNotFoundError as exc:
            raise RobotDataError(
                "example-robot-data is not installed (pip install 'example-robot-data>=6,<7') "
                "and SOTSEQ_ROBOT_DATA is not set"
            ) from exc
        path = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not path.is_dir():
        raise RobotDataError(f"robot data folder {path} does not exist")
    return path


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A loaded robot: the pinocchio model and what sotseq needs to know about it.

    Attributes:
        name: registry name, or the URDF file's stem for a user model.
        model: the pinocchio model (treat as read-only; it is shared through a cache).
        reference_posture: ``(nq,)`` configuration used as the default initial posture.
        urdf_path: the URDF file the model came from.
        has_free_flyer: whether joint 1 is a free-flyer root.
        candidates_path: the default candidate library file, if the robot has one.
        default_contacts: candidate names held as contacts by default (the feet).
        locked_joints: joints no whole-body controller moves (grippers): the stack-of-tasks
            controller keeps them still.
        source: what :func:`load_robot` takes to load this robot again (the registry name, or
            the URDF path of a user model); motion files store it.
        sole: the contact rectangle of each sole frame, (back, front, right, left) extents [m]
            along its x and y axes (None: unknown); the support polygon imitation checks
            balance against.
        standing_posture: ``(nq,)`` the posture a controller starts from standing, where it
            is not the reference posture (:attr:`stance`).
    """

    name: str
    model: pin.Model
    reference_posture: np.ndarray
    urdf_path: Path
    has_free_flyer: bool
    candidates_path: Path | None = None
    default_contacts: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()
    description: str = ""
    source: str = ""
    sole: tuple[float, float, float, float] | None = None
    standing_posture: np.ndarray | None = field(default=None, repr=False)
    _frame_ids: dict[str, int] = field(default_factory=dict, repr=False)

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def stance(self) -> np.ndarray:
        """``(nq,)`` the posture a controller starts from standing: the reference posture,
        with the knees bent where the reference has them straight (G1)."""
        return self.reference_posture if self.standing_posture is None else self.standing_posture

    @property
    def root_nq(self) -> int:
        """Configuration coordinates of the root (7 for a free flyer, else 0)."""
        return 7 if self.has_free_flyer else 0

    @property
    def root_nv(self) -> int:
        return 6 if self.has_free_flyer else 0

    @property
    def joint_names(self) -> list[str]:
        """Names of the non-root joints in pinocchio order (one ``q`` column each)."""
        first = 2 if self.has_free_flyer else 1
        return [str(n) for n in self.model.names[first:]]

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str) -> int:
        """The pinocchio index of frame ``name``; :class:`UnknownFrameError` if absent."""
        if not self._frame_ids:
            self._frame_ids.update({f.name: i for i, f in enumerate(self.model.frames)})
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownFrameError(name, self._frame_ids) from None

    def create_data(self) -> pin.Data:
        return self.model.createData()


def _add_frame(model: pin.Model, extra: ExtraFrame) -> None:
    if not model.existFrame(extra.parent_frame):
        raise UnknownFrameError(extra.parent_frame, [f.name for f in model.frames])
    parent_id = model.getFrameId(extra.parent_frame)
    parent = model.frames[parent_id]
    local = pin.SE3(pin.rpy.rpyToMatrix(np.array(extra.rpy)), np.array(extra.translation))
    frame = pin.Frame(
        extra.name,
        parent.parentJoint,
        parent_id,
        parent.placement * local,
        pin.FrameType.OP_FRAME,
    )
    model.addFrame(frame)


def _build_model(urdf: Path, free_flyer: bool) -> pin.Model:
    if not urdf.is_file():
        raise RobotDataError(f"URDF file {urdf} does not exist")
    try:
        if free_flyer:
            return pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        return pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as exc:
        raise RobotDataError(f"cannot load URDF {urdf}: {exc}") from exc


def _reference_posture(model: pin.Model, srdf: Path | None, reference: str | None) -> np.ndarray:
    if srdf is not None and reference is not None:
        pin.loadReferenceConfigurations(model, str(srdf), False)
        if reference not in model.referenceConfigurations:
            raise RobotDataError(f"SRDF {srdf} has no reference configuration {reference!r}")
        return np.array(model.referenceConfigurations[reference], dtype=float)
    return np.array(pin.neutral(model), dtype=float)


@functools.lru_cache(maxsize=16)
def _load_known(name: str) -> RobotModel:
    spec = ROBOT_SPECS[name]
    root = robot_data_dir()
    urdf = root / spec.urdf
    model = _build_model(urdf, free_flyer=True)
    for extra in spec.extra_frames:
        _add_frame(model, extra)
    srdf = root / spec.srdf if spec.srdf else None
    posture = _reference_posture(model, srdf, spec.reference)
    if spec.reference_root is not None:
        posture[:7] = spec.reference_root
    candidates = CANDIDATES_DIR / f"{name}.json"
    logger.debug("loaded %s from %s (nq=%d, nv=%d)", name, urdf, model.nq, model.nv)
    return RobotModel(
        name=name,
        model=model,
        reference_posture=posture,
        urdf_path=urdf,
        has_free_flyer=True,
        candidates_path=candidates if candidates.is_file() else None,
        default_contacts=spec.default_contacts,
        locked_joints=spec.locked_joints,
        description=spec.description,
        source=name,
        sole=spec.sole,
        standing_posture=_stance(model, posture, spec.stance),
    )


def _stance(
    model: pin.Model, posture: np.ndarray, joints: tuple[tuple[str, float], ...]
) -> np.ndarray:
    stance = posture.copy()
    for name, value in joints:
        stance[model.joints[model.getJointId(name)].idx_q] = value
    return stance


@functools.lru_cache(maxsize=16)
def _load_urdf(path: str, free_flyer: bool) -> RobotModel:
    urdf = Path(path)
    model = _build_model(urdf, free_flyer=free_flyer)
    return RobotModel(
        name=urdf.stem,
        model=model,
        reference_posture=np.array(pin.neutral(model), dtype=float),
        urdf_path=urdf,
        has_free_flyer=free_flyer,
        description=f"user URDF {urdf}",
        source=str(urdf),
    )


def load_robot(name_or_path: str | os.PathLike[str], free_flyer: bool = True) -> RobotModel:
    """Load a known robot by name (``talos``, ``romeo``, ``g1``, ``human``) or a URDF file.

    Args:
        name_or_path: a registry name, or a path ending in ``.urdf``.
        free_flyer: for a URDF path, whether to add a free-flyer root (registry robots are
            humanoids and always get one).

    Raises:
        UnknownRobotError: the name is neither known nor a URDF path.
        RobotDataError: the files are missing or pinocchio cannot parse them.
    """
    text = str(name_or_path)
    if text.lower().endswith(".urdf"):
        return _load_urdf(str(Path(text).resolve()), free_flyer)
    key = text.lower()
    if key not in ROBOT_SPECS:
        raise UnknownRobotError(text, known_robots())
    return _load_known(key)

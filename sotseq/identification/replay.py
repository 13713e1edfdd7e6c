"""Replay: re-simulate a recognised stack and compare it with the observed motion.

This is both the check of an identification (paper §III: imitating is executing the same
stack) and the imitation output: the recognised constraints are held, the recognised tasks run
in selection order with their fitted targets and gains, from the observed initial posture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sotseq.errors import SotseqError
from sotseq.identification.family import WEIGHTED_FAMILY
from sotseq.identification.stack import Stack
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.kinematics import sweep_kinematics
from sotseq.robots.model import RobotModel, load_robot
from sotseq.simulation.controller import StackEntry, StackOfTasksController, StackPhase
from sotseq.simulation.generators import Phase, WeightedEntry, WeightedIKController

CONSTRAINT_GAIN = 50.0  # [1/s] gain that holds contacts and held features in the replay


@dataclass(frozen=True)
class Replay:
    """A re-simulated stack and its distance to the observed motion.

    Attributes:
        motion: the replayed motion (same duration and dt, from the observed start).
        joint_rms: RMS joint error [rad] over frames and non-root joints.
        feature_rms: task name → RMS distance [feature units] between the replayed and the
            observed (smoothed) feature trajectories.
    """

    motion: Motion
    joint_rms: float
    feature_rms: dict[str, float]


REPLAYABLE = ("exponential", "posture-regulariser")


def replay_stack(
    stack: Stack, observed: Motion, candidates: CandidateLibrary | None = None
) -> Replay:
    """Re-simulate ``stack`` from the observed initial posture over the observed window:
    a strict-priority stack with this project's stack-of-tasks controller, a ``weighted-qp``
    one with its weighted IK (:class:`~sotseq.simulation.generators.WeightedIKController`,
    the weights and damping recognised; a ``body-log`` task driven by the world-aligned error
    to the same target).

    Raises:
        SotseqError: a task follows another model than the velocity-resolved stack's
            (exponential tasks, a posture regulariser): the replay controller has no other.
    """
    other = [t for t in stack.tasks if t.model not in (*REPLAYABLE, WEIGHTED_FAMILY)]
    if other:
        raise SotseqError(
            f"replay re-simulates velocity-resolved stacks; {other[0].name!r} follows the "
            f"{other[0].model} model"
        )
    robot = load_robot(stack.robot)
    library = candidates if candidates is not None else load_candidates(robot)
    start = round(stack.t_start / observed.dt)
    stop = round(stack.t_end / observed.dt) + 1
    reference = (
        stack.velocity.q[start:stop] if stack.velocity is not None else observed.q[start:stop]
    )
    duration = (stop - start - 1) * observed.dt
    replayed = _simulated(stack, robot, library, duration, observed, reference[0])
    joints = slice(robot.root_nq, None)
    joint_rms = float(np.sqrt(np.mean((replayed.q[:, joints] - reference[:, joints]) ** 2)))
    tasks = [library[t.name] for t in stack.tasks]
    ours = sweep_kinematics(robot, replayed, tasks, jacobians=False).features
    if stack.sweep is not None:  # the identification's sweep already holds the observed side
        rows = stack.sweep.rows(slice(start, stop))
        theirs = {t.name: stack.sweep.features[t.name][rows] for t in tasks}
    else:
        theirs = sweep_kinematics(robot, replayed, tasks, jacobians=False, q=reference).features
    feature_rms = {
        t.name: float(np.sqrt(np.mean(np.sum((ours[t.name] - theirs[t.name]) ** 2, axis=1))))
        for t in tasks
    }
    return Replay(motion=replayed, joint_rms=joint_rms, feature_rms=feature_rms)


def _simulated(
    stack: Stack,
    robot: RobotModel,
    library: CandidateLibrary,
    duration: float,
    observed: Motion,
    q0: np.ndarray,
) -> Motion:
    """The stack run from ``q0`` over ``duration`` [s], its constraints held."""
    holdable = [library[c.name] for c in stack.constraints if library[c.name].holdable]
    if stack.family == WEIGHTED_FAMILY:
        weighted = tuple(WeightedEntry(task, CONSTRAINT_GAIN, held=True) for task in holdable)
        weighted += tuple(
            WeightedEntry(library[t.name], t.gain, t.weight or 1.0, t.target) for t in stack.tasks
        )
        controller = WeightedIKController(robot, damping=stack.damping or 0.0)
        return controller.simulate(
            [Phase(0.0, weighted, "replay")], duration, observed.dt, q0, observed.contacts
        ).motion
    entries = tuple(StackEntry(task, CONSTRAINT_GAIN, held=True) for task in holdable)
    entries += tuple(StackEntry(library[t.name], t.gain, t.target) for t in stack.tasks)
    return (
        StackOfTasksController(robot)
        .simulate(
            [StackPhase(0.0, entries, "replay")],
            duration,
            observed.dt,
            q0=q0,
            contacts=observed.contacts,
        )
        .motion
    )

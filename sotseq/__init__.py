"""sotseq: recognise which stack of tasks moved a humanoid robot, and sequences of them.

Forward: robots, tasks, the stack-of-tasks controller, scenarios, motion files. Reverse:
:func:`identify_stack` (paper §III) and :func:`replay_stack`. See README.md for the commands;
the method is Hak, Mansard, Stasse, Humanoids 2010.
"""

from sotseq.errors import SotseqError
from sotseq.identification import (
    IdentificationSettings,
    Stack,
    identify_stack,
    stack_to_json,
)
from sotseq.identification.replay import replay_stack
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.motion import Motion, make_motion
from sotseq.robots import RobotModel, known_robots, load_robot
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.simulation.controller import Simulation, StackEntry, StackOfTasksController, StackPhase
from sotseq.simulation.scenarios import SCENARIOS, generate

__version__ = "0.1.0"

__all__ = [
    "SCENARIOS",
    "CandidateLibrary",
    "IdentificationSettings",
    "Motion",
    "RobotModel",
    "Simulation",
    "SotseqError",
    "Stack",
    "StackEntry",
    "StackOfTasksController",
    "StackPhase",
    "generate",
    "identify_stack",
    "known_robots",
    "load_candidates",
    "load_robot",
    "make_motion",
    "read_motion",
    "replay_stack",
    "stack_to_json",
    "write_motion",
]

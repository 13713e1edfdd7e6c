"""sotseq: recognise which stack of tasks moved a humanoid robot, and sequences of them.

The forward half (robots, tasks, the stack-of-tasks controller, scenarios, motion files) is
here; see README.md for the commands and DESIGN notes for the method (Hak, Mansard, Stasse,
Humanoids 2010).
"""

from sotseq.candidates import CandidateLibrary, load_candidates
from sotseq.controller import Simulation, StackEntry, StackOfTasksController, StackPhase
from sotseq.errors import SotseqError
from sotseq.motion import Motion, make_motion
from sotseq.motion_io import read_motion, write_motion
from sotseq.robots import RobotModel, known_robots, load_robot
from sotseq.scenarios import SCENARIOS, generate

__version__ = "0.1.0"

__all__ = [
    "SCENARIOS",
    "CandidateLibrary",
    "Motion",
    "RobotModel",
    "Simulation",
    "SotseqError",
    "StackEntry",
    "StackOfTasksController",
    "StackPhase",
    "generate",
    "known_robots",
    "load_candidates",
    "load_robot",
    "make_motion",
    "read_motion",
    "write_motion",
]

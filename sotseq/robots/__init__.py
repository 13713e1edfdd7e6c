"""Robots: the model registry, the candidate task libraries, and the kinematics sweep.

- :mod:`sotseq.robots.model`: robot models from example-robot-data or a URDF (``load_robot``).
- :mod:`sotseq.robots.candidates`: the candidate task library of a robot (data files).
- :mod:`sotseq.robots.kinematics`: one sweep computing every candidate's feature and Jacobian.
"""

from sotseq.robots.model import RobotModel, known_robots, load_robot

__all__ = ["RobotModel", "known_robots", "load_robot"]

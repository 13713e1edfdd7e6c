"""Simulation, the forward direction: controllers that turn a stack of tasks into a motion.

- :mod:`sotseq.simulation.controller`: the strict-priority stack-of-tasks controller.
- :mod:`sotseq.simulation.generators`: the other controller families (weighted IK, second-order
  PD, minimum-jerk tracking).
- :mod:`sotseq.simulation.pink_controller`: a peer controller we did not write, pink's
  weighted-QP differential IK (optional ``pin-pink``), driving the candidates' tasks.
- :mod:`sotseq.simulation.scenarios`: named scenarios with their ground truth.
"""

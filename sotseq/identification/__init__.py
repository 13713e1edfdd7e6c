"""Identification, the reverse direction: which stack of tasks produced a motion (paper §III).

- :mod:`sotseq.identification.velocity`: joint velocities and the noise floor from q(t).
- :mod:`sotseq.identification.task_models`: task models (exponential, second-order, minimum
  jerk) and their fits.
- :mod:`sotseq.identification.context`: the settings, and the per-motion preparation (velocity
  estimate, kinematics sweep, noise draws) every window reuses.
- :mod:`sotseq.identification.window`: one window's arrays, its candidates' parameter fits and
  the held-feature test.
- :mod:`sotseq.identification.projector`: the null-space projectors (constraints, updates).
- :mod:`sotseq.identification.regulariser`: the posture regulariser, first and second order.
- :mod:`sotseq.identification.selection`: the selection loop, the preferences between
  candidates and the stop test.
- :mod:`sotseq.identification.stack`: the recognised stack and its JSON document.
- :mod:`sotseq.identification.identify`: the orchestration — the task model per window, the
  constraints, the selection, the stack.
- :mod:`sotseq.identification.replay`: re-running a recognised stack to check it.
- :mod:`sotseq.identification.plausibility`: the ranges outside which a fitted parameter is
  reported unidentifiable.
- :mod:`sotseq.identification.weighted`: weighted-task identification of a weighted-QP IK
  (the velocities it predicts, fitted to the motion), beside the strict-priority one.
"""

from sotseq.identification.context import (
    IdentificationContext,
    IdentificationSettings,
    prepare_identification,
)
from sotseq.identification.identify import identify_stack, identify_window, projected_motion_norms
from sotseq.identification.stack import (
    STACK_SCHEMA,
    UNEXPLAINED_LIMIT,
    RecognisedTask,
    Stack,
    stack_to_json,
)
from sotseq.identification.weighted import WeightedStack, WeightedTask, identify_weighted

__all__ = [
    "STACK_SCHEMA",
    "UNEXPLAINED_LIMIT",
    "IdentificationContext",
    "IdentificationSettings",
    "RecognisedTask",
    "Stack",
    "WeightedStack",
    "WeightedTask",
    "identify_stack",
    "identify_weighted",
    "identify_window",
    "prepare_identification",
    "projected_motion_norms",
    "stack_to_json",
]

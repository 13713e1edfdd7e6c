"""Identification, the reverse direction: which stack of tasks produced a motion (paper §III).

- :mod:`sotseq.identification.velocity`: joint velocities and the noise floor from q(t).
- :mod:`sotseq.identification.task_models`: task models (exponential, second-order, minimum
  jerk) and their fits.
- :mod:`sotseq.identification.identify`: selection by projection, the regulariser, the stop
  test, and the stack document.
- :mod:`sotseq.identification.replay`: re-running a recognised stack to check it.
"""

from sotseq.identification.identify import (
    STACK_SCHEMA,
    IdentificationContext,
    IdentificationSettings,
    Stack,
    identify_stack,
    identify_window,
    prepare_identification,
    projected_motion_norms,
    stack_to_json,
)

__all__ = [
    "STACK_SCHEMA",
    "IdentificationContext",
    "IdentificationSettings",
    "Stack",
    "identify_stack",
    "identify_window",
    "prepare_identification",
    "projected_motion_norms",
    "stack_to_json",
]

"""Imitation: execute a recognised stack of tasks on another robot (issue 16).

- :mod:`~sotseq.imitation.plan`: the segments to run, from a stack or segments document;
- :mod:`~sotseq.imitation.bodies`: body measures and the mapping of targets between bodies;
- :mod:`~sotseq.imitation.imitate`: the imitator's simulation;
- :mod:`~sotseq.imitation.report`: what was reached, how fast, limits, balance.
"""

from sotseq.imitation.bodies import TargetMapping
from sotseq.imitation.imitate import MODES, Imitation, LiveImitation, imitate, recognise
from sotseq.imitation.report import REPORT_SCHEMA, imitation_report

__all__ = [
    "MODES",
    "REPORT_SCHEMA",
    "Imitation",
    "LiveImitation",
    "TargetMapping",
    "imitate",
    "imitation_report",
    "recognise",
]

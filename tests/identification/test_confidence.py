"""Whether each task above a posture regulariser is needed (issue 13): one the regulariser
explains as well (its side effect) is left out, and a stack that still carries one is
doubtful."""

from __future__ import annotations

import numpy as np
import pytest

from sotseq.identification import IdentificationSettings, identify_stack
from sotseq.identification import identify as identify_module
from sotseq.identification.identify import NEEDED_RISE, _needed
from sotseq.simulation.scenarios import generate

# what these tests check is the strict-priority stack's, before any weighted QP is compared
STRICT = IdentificationSettings(family="strict-priority")


def test_needed_is_the_rise_of_the_regularisers_chi_over_its_scale() -> None:
    ratios = [0.99, 1.0, 1.0 + NEEDED_RISE / 2, 1.0 + NEEDED_RISE, 3.0]
    assert [_needed(r) for r in ratios] == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])


def _truth(simulation) -> set[str]:
    return {t["name"] for t in simulation.motion.truth["segments"][0]["tasks"] if not t["held"]}


def test_a_hand_the_regulariser_drags_is_left_out(monkeypatch: pytest.MonkeyPatch) -> None:
    """pink's right-hand reach at σ = 1e-3 rad, seed 7: its posture cost drags the left hand
    toward the reference posture along a decay that fits an exponential, and the left hand
    was selected above the regulariser; removed, it leaves the regulariser's fit as it was,
    so it is left out and the selection run again."""
    simulation = generate("pink-right-hand", seed=7, noise=1e-3)
    with monkeypatch.context() as patch:  # every task needed: the selection as it was
        patch.setattr(identify_module, "_needed", lambda ratio: 1.0)
        before = identify_stack(simulation.motion, settings=STRICT)
    assert set(before.names) == _truth(simulation) | {"left_hand"}  # the case in question
    stack = identify_stack(simulation.motion, settings=STRICT)
    assert set(stack.names) == _truth(simulation)
    assert stack.confidence > 0.5


@pytest.mark.parametrize(("scenario", "noise"), [("pink-right-hand", 1e-3), ("qp-both-hands", 0)])
def test_needed_tasks_keep_the_stacks_confidence(scenario: str, noise: float) -> None:
    simulation = generate(scenario, seed=0, noise=noise)
    stack = identify_stack(simulation.motion, settings=STRICT)
    assert set(stack.names) == _truth(simulation)
    weakest = min(t.confidence for t in stack.tasks)
    assert stack.confidence == pytest.approx(np.clip(1.0 - stack.unexplained, 0, 1) * weakest)

"""Error conventions as candidate parameters (issue 13): a frame position driven as pink's
``FrameTask`` drives it (body-frame log₆ to a target pose) is fitted under that convention,
checked against pinocchio's log₆, finite differences, a hand-built trajectory and pink itself."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import CandidateLibraryError
from sotseq.identification import identify_stack
from sotseq.identification.stack import stack_to_json
from sotseq.identification.task_models import (
    TASK_MODELS,
    FrameLogExponentialModel,
    body_log_translation,
    target_rotation,
)
from sotseq.robots.candidates import load_candidates
from sotseq.simulation.scenarios import generate
from sotseq.tasks import KinematicState, build_task
from sotseq.tasks.frame_position_task import body_log_jacobian
from sotseq.tasks.rotations import so3_log


def _random_poses(seed: int, n: int) -> list[pin.SE3]:
    """Poses drawn from numpy (pinocchio's ``SE3.Random`` uses C++'s unseeded ``rand``)."""
    rng = np.random.default_rng(seed)
    return [pin.exp6(pin.Motion(rng.uniform(-1.0, 1.0, 3), rng.uniform(-3.0, 3.0, 3)))
            for _ in range(n)]  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_body_log_error_is_the_translation_of_pinocchios_log6(seed: int) -> None:
    print(f"seed {seed}")
    *frames, target = _random_poses(seed, 9)
    positions = np.array([f.translation for f in frames])
    rotations = np.array([f.rotation for f in frames])
    error = body_log_translation(target.translation, target.rotation, positions, rotations)
    expected = np.array([pin.log6(f.inverse() * target).vector[:3] for f in frames])
    np.testing.assert_allclose(error, expected, atol=1e-12)


def test_the_rotation_log_is_accurate_up_to_a_half_turn() -> None:
    """Near π the skew part vanishes; the angle and axis must still be exact to rounding."""
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.pi - np.logspace(-9, -1, 200), np.logspace(-9, 0.4, 200)])
    rotations = np.array([pin.exp3(a * t) for a, t in zip(axes, angles, strict=True)])
    omega = so3_log(rotations)
    np.testing.assert_allclose(np.linalg.norm(omega, axis=1), angles, atol=1e-9)
    back = np.array([pin.exp3(w) for w in omega])
    np.testing.assert_allclose(back, rotations, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_body_log_jacobian_matches_finite_differences_on_talos(talos, seed: int) -> None:
    """∂e/∂q against (e(q ⊕ hδ) − e(q ⊖ hδ)) / 2h along random tangent directions δ."""
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    task = build_task(
        talos,
        {"name": "hand", "kind": "frame_position", "frame": "gripper_right_base_link",
         "conventions": ["world", "body-log"]},
    )  # fmt: skip
    target = _random_poses(seed, 1)[0]
    q = talos.reference_posture.copy()
    q[talos.root_nq :] += rng.uniform(-0.3, 0.3, talos.nq - talos.root_nq)
    state = KinematicState(talos).update(q)

    def error(configuration: np.ndarray) -> np.ndarray:
        s = KinematicState(talos).update(configuration)
        placement = task.placement(s)
        return body_log_translation(
            target.translation, target.rotation, placement.translation[None],
            placement.rotation[None],
        )[0]  # fmt: skip

    extras = task.extras(state)
    jacobian = body_log_jacobian(
        target.translation,
        target.rotation,
        task.feature(state)[None],
        extras["rotation"][None],
        extras["local_jacobian"][None],
    )[0]
    h = 1e-6
    for _ in range(4):
        delta = rng.normal(size=talos.nv)
        plus = error(pin.integrate(talos.model, q, h * delta))
        minus = error(pin.integrate(talos.model, q, -h * delta))
        np.testing.assert_allclose(jacobian @ delta, (plus - minus) / (2 * h), atol=1e-6)


def test_the_body_log_model_recovers_a_hand_built_decay() -> None:
    """T(t) = T* exp₆(ν(t))⁻¹ with ν = (e₀ e^{−λt}, ω(t)): the frame's body-log error decays
    exponentially while its orientation turns freely; the fit gives T*, λ and e₀ back."""
    target = pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.5])), np.array([0.4, -0.3, 0.9]))
    times = np.arange(0.0, 3.0, 0.005)
    gain, start = 2.5, np.array([-0.15, 0.10, 0.20])
    frames = [
        target
        * pin.exp6(np.concatenate([start * np.exp(-gain * t), [0.4 * t, -0.2, 0.3 * t]])).inverse()
        for t in times
    ]
    positions = np.array([f.translation for f in frames])
    rotations = np.array([f.rotation for f in frames])
    world = TASK_MODELS["exponential"].fit(times, positions)
    assert world.residual_rms > 1e-3  # the path bows: the world-aligned decay does not fit
    fit = FrameLogExponentialModel().fit(times, positions, rotations, world)
    assert fit.convention == "body-log"
    assert fit.residual_rms < 1e-8
    np.testing.assert_allclose(fit.target, target.translation, atol=1e-7)
    np.testing.assert_allclose(fit.gain, gain, rtol=1e-6)
    np.testing.assert_allclose(fit.start, start, atol=1e-7)
    np.testing.assert_allclose(target_rotation(fit), target.rotation, atol=1e-4)


def test_a_convention_list_must_start_with_world_and_name_known_ones(talos) -> None:
    spec = {"name": "hand", "kind": "frame_position", "frame": "gripper_right_base_link"}
    for bad in (["body-log"], ["world", "screen"], []):
        with pytest.raises(CandidateLibraryError, match="conventions"):
            build_task(talos, {**spec, "conventions": bad})
    task = build_task(talos, {**spec, "conventions": ["world", "body-log"]})
    assert task.spec()["conventions"] == ["world", "body-log"]
    assert "conventions" not in build_task(talos, spec).spec()


def test_shipped_libraries_try_the_body_frame_convention_for_the_hands(talos) -> None:
    library = load_candidates(talos)
    assert library["right_hand"].conventions == ("world", "body-log")
    assert library["left_hand"].conventions == ("world", "body-log")


@pytest.mark.parametrize("seed", [0, 1])
def test_this_projects_own_reaches_keep_the_world_convention(seed: int) -> None:
    print(f"seed {seed}")
    stack = identify_stack(generate("reach-task", seed=seed, noise=1e-3).motion)
    assert {t.convention for t in stack.tasks} == {"world"}


pink = pytest.importorskip("pink")


@pytest.mark.parametrize("scenario", ["pink-right-hand", "pink-both-hands"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pinks_hands_are_found_under_its_own_convention(scenario: str, seed: int) -> None:
    """Noiseless pink: the exact set (the hands and the posture regulariser), the hands under
    ``body-log``, their targets within 1 cm and their gains within 10 % of pink's decay rate
    −ln(1 − α)/dt."""
    print(f"seed {seed}")
    generated = generate(scenario, seed=seed)
    truth = {t["name"]: t for t in generated.motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_stack(generated.motion)
    assert set(stack.names) == set(truth)
    document = stack_to_json(stack)
    for task in document["tasks"]:
        if task["kind"] != "frame_position":
            continue
        assert task["error_convention"] == "body-log"
        expected = truth[task["name"]]
        assert np.linalg.norm(np.subtract(task["target"], expected["target"])) < 0.01
        assert abs(task["gain"] - expected["decay_rate"]) < 0.1 * expected["decay_rate"]


def test_a_stack_whose_regulariser_does_not_fit_does_not_win_by_having_fewer_tasks() -> None:
    """pink-both-hands seed 2 at σ = 1e-3: a stack of one hand and a regulariser at confidence
    0 once beat the exponential stack that has both hands."""
    stack = identify_stack(generate("pink-both-hands", seed=2, noise=1e-3).motion)
    assert {"right_hand", "left_hand"} <= set(stack.names)
    assert all(t.confidence > 0 for t in stack.tasks)

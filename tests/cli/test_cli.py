"""The installed ``sotseq`` command, run as a user runs it (a subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sotseq.io.motion_files import read_motion

SOTSEQ = str(Path(sys.executable).with_name("sotseq"))


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([SOTSEQ, *args], capture_output=True, text=True, timeout=300)


def test_robots_lists_talos_with_candidates() -> None:
    result = run("robots")
    assert result.returncode == 0, result.stderr
    assert "talos" in result.stdout and "39" in result.stdout and "38" in result.stdout
    assert "feet_distance" in result.stdout


def test_simulate_then_plot(tmp_path: Path) -> None:
    motion_path = tmp_path / "m.npz"
    result = run("simulate", "reach-task", "--seed", "0", "-o", str(motion_path))
    assert result.returncode == 0, result.stderr
    assert "left_hand" in result.stdout and "right_hand" in result.stdout
    motion = read_motion(motion_path)
    assert motion.n_frames == 601 and motion.robot == "talos"
    figure = tmp_path / "m.png"
    result = run("plot", str(motion_path), "-o", str(figure))
    assert result.returncode == 0, result.stderr
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_count_and_noise(tmp_path: Path) -> None:
    result = run(
        "simulate", "scale", "--seed", "4", "--count", "2", "--noisy", "-o", str(tmp_path / "s.csv")
    )
    assert result.returncode == 0, result.stderr
    first, second = (read_motion(tmp_path / f"s_{i:03d}.csv") for i in range(2))
    assert not np.allclose(first.q, second.q)
    clean = run("simulate", "scale", "--seed", "4", "-o", str(tmp_path / "c.npz"))
    assert clean.returncode == 0, clean.stderr
    residual = first.q[:, 7:] - read_motion(tmp_path / "c.npz").q[:, 7:]
    assert residual.std() == pytest.approx(1e-3, rel=0.05)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("plot", "absent.npz", "-o", "x.png"), "motion file absent.npz does not exist"),
        (("simulate", "scale", "--robot", "hrp2", "-o", "x.npz"), "talos only"),
        (
            ("simulate", "scale", "--noise", "-1", "-o", "x.npz"),
            "argument --noise: -1 is outside [0, 1] rad",
        ),
        (("simulate", "scale", "-o", "x.bvhx"), "unsupported motion file"),
        (("plot", "m.json", "-o", "x.png"), "cannot read JSON motion"),
        (("plot", "hrp2.json", "-o", "x.png"), "unknown robot 'hrp2'; known: g1, human"),
    ],
)
def test_errors_are_one_line_and_nonzero(tmp_path: Path, args: tuple[str, ...], message: str):
    (tmp_path / "m.json").write_text("{broken")
    (tmp_path / "hrp2.json").write_text('{"robot": "hrp2", "dt": 0.005, "q": [[0.0], [0.0]]}')
    result = subprocess.run(
        [SOTSEQ, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("sotseq: error: ") and message in lines[0]
    assert "Traceback" not in result.stderr


def test_plot_with_unknown_task_name(tmp_path: Path) -> None:
    motion_path = tmp_path / "m.npz"
    assert run("simulate", "reach-no-task", "-o", str(motion_path)).returncode == 0
    result = run("plot", str(motion_path), "--tasks", "right_hand,third_arm", "-o", "x.png")
    assert result.returncode == 2
    assert "unknown task 'third_arm'; known: com" in result.stderr


def test_identify_writes_stack_plot_and_replay(tmp_path: Path) -> None:
    import json

    motion_path = tmp_path / "m.npz"
    assert (
        run("simulate", "reach-task", "--seed", "1", "--noisy", "-o", str(motion_path)).returncode
        == 0
    )
    stack_path, figure, replay = tmp_path / "s.json", tmp_path / "f.png", tmp_path / "r.npz"
    result = run(
        "identify", str(motion_path), "-o", str(stack_path), "--plot", str(figure),
        "--replay", str(replay),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "right_hand" in result.stdout and "left_hand" in result.stdout
    document = json.loads(stack_path.read_text())
    assert document["schema"] == "sotseq/stack/v1"
    assert {t["name"] for t in document["tasks"]} == {"right_hand", "left_hand"}
    assert all({"name", "kind", "frame", "target", "gain"} <= set(t) for t in document["tasks"])
    assert figure.read_bytes()[:4] == b"\x89PNG"
    replayed = read_motion(replay)
    original = read_motion(motion_path)
    assert replayed.n_frames == original.n_frames
    assert np.sqrt(np.mean((replayed.q[:, 7:] - original.q[:, 7:]) ** 2)) < 5e-3


def test_projection_separates_task_from_no_task(tmp_path: Path) -> None:
    for scenario in ("reach-no-task", "reach-task"):
        path = str(tmp_path / f"{scenario}.npz")
        assert run("simulate", scenario, "--seed", "0", "--noisy", "-o", path).returncode == 0
    result = run(
        "projection", str(tmp_path / "reach-no-task.npz"), str(tmp_path / "reach-task.npz"),
        "--tasks", "right_hand", "-o", str(tmp_path / "fig3.png"),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    energies = [float(line.rsplit("=", 1)[1]) for line in result.stdout.splitlines() if "∫" in line]
    assert len(energies) == 2 and energies[1] > 10 * energies[0]


def test_evaluate_prints_figures() -> None:
    result = run("evaluate", "--scenario", "reach-no-task", "--n", "2", "--noise", "0")
    assert result.returncode == 0, result.stderr
    assert "exact_set_accuracy" in result.stdout and "│ 1 " in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("identify", "absent.npz"), "does not exist"),
        (("identify", "m.npz", "--contacts", "third_foot"), "unknown task 'third_foot'"),
        (("identify", "m.npz", "--window", "0"), "--window: 0 is outside [0.001, 10] s"),
        (("identify", "m.npz", "--noise", "nan"), "--noise: nan is outside [0, 1] rad"),
        (("evaluate", "--n", "0"), "--n: 0 is outside [1, 10000]"),
    ],
)
def test_identify_errors(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    assert run("simulate", "reach-no-task", "-o", str(tmp_path / "m.npz")).returncode == 0
    result = subprocess.run(
        [SOTSEQ, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert result.returncode == 2, result.stdout
    assert message in result.stderr and "Traceback" not in result.stderr


def test_train_and_segment(tmp_path: Path) -> None:
    import json

    demos = tmp_path / "demos" / "boxing.npz"
    demos.parent.mkdir()
    result = run(
        "simulate", "boxing", "--seed", "1000", "--count", "4", "--noisy", "-o", str(demos)
    )
    assert result.returncode == 0, result.stderr
    paths = sorted(str(p) for p in demos.parent.glob("*.npz"))
    model = tmp_path / "models" / "tiny"
    result = run("train", *paths, "--labels", "-o", str(model))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "models" / "tiny.json").is_file()
    motion = tmp_path / "test.npz"
    assert run("simulate", "boxing", "--seed", "7", "--noisy", "-o", str(motion)).returncode == 0
    out, figure = tmp_path / "segments.json", tmp_path / "timeline.png"
    result = run(  # the shipped model
        "segment", str(motion), "-o", str(out), "--plot", str(figure), "--online"
    )
    assert result.returncode == 0, result.stderr
    online = result.stdout[result.stdout.index("online: labels") :]
    assert online.count("jab") + online.count("uppercut") + online.count("hook") >= 2
    document = json.loads(out.read_text())
    assert document["schema"] == "sotseq/segments/v1" and document["model"] == "boxing-talos"
    truth = read_motion(motion).truth["segments"]
    assert [s["label"] for s in document["segments"]] == [s["label"] for s in truth]
    assert figure.read_bytes()[:4] == b"\x89PNG"
    result = run("segment", str(motion), "--model", str(tmp_path / "models" / "tiny.json"))
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("segment", "m.npz", "--model", "broken.json"), "cannot read model file"),
        (("segment", "m.npz", "--model", "nope"), "unknown model 'nope'"),
        (("segment", "m.npz", "--model", "../etc"), "does not exist"),
        (("segment", "short.npz"), "segmentation needs"),
        (("segment", "romeo.npz"), "trained for robot 'talos'"),
        (("train", "m.npz", "-o", "models/x"), "needs --states"),
        (("train", "m.npz", "--labels", "-o", "models/.hidden"), "invalid model name"),
        (("train", "plain.npz", "--labels", "-o", "models/x"), "no labelled segments"),
    ],
)
def test_sequence_errors(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    from sotseq.io.motion_files import write_motion
    from sotseq.simulation.scenarios import generate

    motion = generate("boxing", seed=0, duration=1.0).motion
    write_motion(motion, tmp_path / "m.npz")
    write_motion(type(motion)(**{**motion.__dict__, "truth": None}), tmp_path / "plain.npz")
    short = type(motion)(**{**motion.__dict__, "q": motion.q[:30]})
    write_motion(short, tmp_path / "short.npz")
    romeo = {"robot": "romeo", "dt": 0.01, "q": [[0, 0, 0, 0, 0, 0, 1] + [0.0] * 55] * 50}
    (tmp_path / "romeo.json").write_text(json.dumps(romeo))
    (tmp_path / "broken.json").write_text("{")
    args = tuple("romeo.json" if a == "romeo.npz" else a for a in args)
    result = subprocess.run(
        [SOTSEQ, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert result.returncode == 2, result.stdout
    assert message in result.stderr and "Traceback" not in result.stderr


def test_identify_prints_a_few_joints_at_a_limit_and_writes_them_all(tmp_path: Path) -> None:
    """Romeo's 24 locked fingers sit at their limits: the CLI names a few, the JSON all."""
    from sotseq.cli.identification import MAX_LIMITED_SHOWN
    from sotseq.io.motion_files import write_motion
    from sotseq.robots.candidates import load_candidates
    from sotseq.robots.model import load_robot
    from sotseq.simulation.controller import StackEntry, StackOfTasksController, StackPhase
    from sotseq.tasks import KinematicState

    romeo = load_robot("romeo")
    library = load_candidates(romeo)
    state = KinematicState(romeo).update(romeo.stance)
    held = [
        StackEntry(library[n], 50.0, library[n].feature(state), held=True)
        for n in ("left_foot", "right_foot", "com")
    ]
    target = library["right_hand"].feature(state) + np.array([0.1, -0.05, 0.1])
    phase = StackPhase(0.0, (*held, StackEntry(library["right_hand"], 3.0, target)), "reach")
    motion = (
        StackOfTasksController(romeo)
        .simulate([phase], 2.0, 0.005, q0=romeo.stance, contacts=("left_foot", "right_foot"))
        .motion
    )
    motion_path, stack_path = tmp_path / "romeo.npz", tmp_path / "s.json"
    write_motion(motion, motion_path)
    result = run("identify", str(motion_path), "-o", str(stack_path))
    assert result.returncode == 0, result.stderr
    limited = json.loads(stack_path.read_text())["limited_joints"]
    assert len(limited) >= len(romeo.locked_joints) > MAX_LIMITED_SHOWN
    hidden = len(limited) - MAX_LIMITED_SHOWN
    assert f"{hidden} more joints at a limit (the JSON)" in " ".join(result.stdout.split())

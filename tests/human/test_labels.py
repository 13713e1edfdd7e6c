"""Scoring ``actions`` against a labels file (``sotseq.human.evaluation``, ``evaluate --mocap``).

The labels are the clips' own (``labels.json`` beside them, written from the documented
content of each clip, not from this code's output); the CLI cases use a folder holding a link
to one real clip and labels written here, right or deliberately wrong.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import MOCAP

from sotseq.cli import main
from sotseq.errors import SotseqError
from sotseq.human.actions import ActionReport, Movement, Step, fit_points
from sotseq.human.evaluation import LABELS_SCHEMA, ClipLabels, read_labels, score_clip

REACH_CLIP = "dataset-2_raise-up-right-hand_normal_001.bvh"


def labels_document(**clips: dict) -> dict:
    return {"schema": LABELS_SCHEMA, "clips": clips}


def entry(punches=(0, 0), reaches=(0, 0), walking=False) -> dict:
    return {
        "punches": {"left": punches[0], "right": punches[1]},
        "reaches": {"left": reaches[0], "right": reaches[1]},
        "walking": walking,
    }


def test_the_clips_labels_file_reads():
    path = MOCAP / "labels.json"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    labels = read_labels(path)
    assert len(labels) == len(list(MOCAP.glob("*.bvh")))
    assert labels["dataset-1_punch_normal_001.bvh"].punches == {"left": 5, "right": 0}
    assert labels["dataset-1_punch_normal_001.bvh"].reaches == {"left": None, "right": None}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "labels file"),
        (b"\xff\xfe\x00".decode("latin-1"), "labels file"),
        ('{"schema": "other/v1", "clips": {}}', "expected schema"),
        ("[]", "not a labels file"),
        (json.dumps({"schema": LABELS_SCHEMA, "clips": {}}), "non-empty"),
        (json.dumps(labels_document(a=entry(punches=(-1, 0)))), "must be a count"),
        (json.dumps(labels_document(a=entry(punches=(True, 0)))), "must be a count"),
        (json.dumps(labels_document(a=entry(reaches=(1.5, 0)))), "must be a count"),
        (json.dumps(labels_document(a={"punches": {"middle": 1}})), "keys left and right"),
        (json.dumps(labels_document(a={"walking": "yes"})), "walking must be"),
        (json.dumps(labels_document(a=[1, 2])), "must be an object"),
    ],
    ids=[
        "not json", "not utf-8", "schema", "array", "no clips", "negative", "boolean",
        "fraction", "side", "walking", "entry",
    ],
)  # fmt: skip
def test_bad_labels_files_are_refused_with_the_reason(tmp_path, text, message):
    path = tmp_path / "labels.json"
    path.write_text(text, encoding="latin-1")
    with pytest.raises(SotseqError, match=message):
        read_labels(path)


def _movement(effector: str, label: str) -> Movement:
    t = np.arange(10) * 0.01
    fit, _ = fit_points(t, np.outer(t, [1.0, 0.0, 0.0]))
    zeros = np.zeros(3)
    return Movement(effector, 0, 10, 0.0, 0.1, label, 2.0, zeros, zeros, fit, fit)


def test_scores_compare_only_what_is_labelled():
    report = ActionReport(
        movements=(
            _movement("left_hand", "punch"),
            _movement("left_hand", "punch"),
            _movement("right_hand", "reach"),
            _movement("right_hand", "gesture"),
        ),
        locomotion=((1.0, 2.0),),
        duration=3.0,
        steps=(Step("left_foot", 0, 5, 0.0, 0.05, np.array([0.3, 0.0])),),
    )
    exact = ClipLabels({"left": 2, "right": 0}, {"left": None, "right": 1}, True)
    assert score_clip("a", exact, report).passed
    unlabelled = ClipLabels({"left": None, "right": None}, {"left": None, "right": None}, None)
    assert score_clip("a", unlabelled, report).passed
    wrong = ClipLabels({"left": 1, "right": 0}, {"left": 0, "right": 1}, False)
    score = score_clip("a", wrong, report)
    assert score.mismatches == (
        "punches.left: 2 (labelled 1)",
        "walking: True (labelled False)",
    )
    assert score.found == {
        "punches": {"left": 2, "right": 0},
        "reaches": {"left": 0, "right": 1},
        "walking": True,
    }


@pytest.fixture
def one_clip_folder(tmp_path) -> Path:
    """A folder with a link to the real reach clip (not a copy) and no labels yet."""
    source = MOCAP / REACH_CLIP
    if not source.exists():
        pytest.skip(f"{source} is absent")
    (tmp_path / REACH_CLIP).symlink_to(source)
    return tmp_path


def _write_labels(folder: Path, **clips: dict) -> None:
    (folder / "labels.json").write_text(json.dumps(labels_document(**clips)))


@pytest.mark.parametrize("cartesian", [False, True], ids=["retargeted", "joints"])
def test_evaluate_mocap_passes_on_right_labels(one_clip_folder, capsys, cartesian):
    _write_labels(one_clip_folder, **{REACH_CLIP: entry(reaches=(0, 1))})
    out = one_clip_folder / "score.json"
    argv = ["evaluate", "--mocap", str(one_clip_folder), "--json", str(out)]
    code = main(argv + (["--cartesian"] if cartesian else []))
    captured = capsys.readouterr()
    assert code == 0, captured
    assert "clips_passed 1" in captured.out
    document = json.loads(out.read_text())
    assert document["clips_passed"] == 1 and document["rows"][0]["passed"] is True
    assert document["rows"][0]["found"]["reaches"] == {"left": 0, "right": 1}


def test_evaluate_mocap_fails_and_says_where_on_wrong_labels(one_clip_folder, capsys):
    _write_labels(one_clip_folder, **{REACH_CLIP: entry(punches=(0, 1), walking=True)})
    code = main(["evaluate", "--mocap", str(one_clip_folder)])
    captured = capsys.readouterr()
    assert code == 1
    assert "punches.right: 0 (labelled 1)" in captured.out
    assert "walking: False (labelled True)" in captured.out


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda d: None, "labels.json"),  # no labels.json
        (lambda d: _write_labels(d, **{"missing.bvh": entry()}), "labelled clips missing"),
        (lambda d: (d / "labels.json").write_text("[1"), "labels file"),
        (lambda d: _write_labels(d, **{"../x.bvh": entry()}), "must be file names"),
        (lambda d: _write_labels(d, **{"/etc/hosts": entry()}), "must be file names"),
    ],
    ids=["no labels", "missing clip", "corrupt labels", "parent path", "absolute path"],
)
def test_evaluate_mocap_bad_folders_are_one_line_errors(one_clip_folder, capsys, setup, message):
    setup(one_clip_folder)
    code = main(["evaluate", "--mocap", str(one_clip_folder)])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sotseq: error:"), captured.err
    assert re.search(message, lines[0]), lines[0]


def test_evaluate_mocap_on_a_file_is_an_error(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["evaluate", "--mocap", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err

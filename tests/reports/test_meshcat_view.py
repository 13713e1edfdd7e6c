"""The browser view: ``sotseq.reports.meshcat_view`` and ``sotseq view`` (live and ``--html``).

The page is checked three ways: its meshcat commands (where each robot is, the animation),
a live server's websocket (both robots sent, then moving), and a screenshot of the page in
headless Chromium (both robots visible, apart).
"""

from __future__ import annotations

import base64
import re
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from conftest import free_port
from PIL import Image
from scipy import ndimage
from view_motions import write_pair

from sotseq.cli import main
from sotseq.errors import OptionalDependencyError, ViewError
from sotseq.reports import meshcat_view
from sotseq.reports.meshcat_view import IMITATOR_OFFSET, LOOK_HEIGHT, _three_js_pose
from sotseq.robots.model import load_robot

CHROMIUM = Path("/usr/bin/chromium")
COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')
SCREEN = (1024, 768)  # [px] width, height of the screenshot


def page_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands a static page replays, decoded."""
    return [umsgpack.unpackb(base64.b64decode(data)) for data in COMMAND.findall(html)]


def translation(command: dict[str, Any]) -> np.ndarray:
    """``(3,)`` the translation of a ``set_transform`` command (column-major 4 × 4)."""
    return np.array(command["matrix"], dtype=float).reshape(4, 4).T[:3, 3]


@pytest.fixture(scope="module")
def pair(tmp_path_factory, reach_motion) -> tuple[Path, Path]:
    return write_pair(reach_motion, tmp_path_factory.mktemp("view"))


@pytest.fixture(scope="module")
def page(pair, tmp_path_factory) -> Path:
    """``sotseq view teacher.npz imitator.npz --html page.html``."""
    path = tmp_path_factory.mktemp("page") / "page.html"
    assert main(["view", str(pair[0]), str(pair[1]), "--html", str(path)]) == 0
    return path


def test_page_places_the_imitator_beside_the_teacher(page) -> None:
    commands = page_commands(page.read_text())
    transforms = {c["path"]: c for c in commands if c["type"] == "set_transform"}
    np.testing.assert_allclose(translation(transforms["/meshcat/teacher"]), 0.0)
    beside = [0.0, IMITATOR_OFFSET, 0.0]
    np.testing.assert_allclose(translation(transforms["/meshcat/imitator"]), beside)
    # both roots start above the origin: the scene is shifted to centre them for the camera
    shift = [0.0, -IMITATOR_OFFSET / 2, -LOOK_HEIGHT]
    np.testing.assert_allclose(translation(transforms["/meshcat"]), shift, atol=1e-12)
    np.testing.assert_allclose(translation(transforms["/Grid"]), [0, 0, -LOOK_HEIGHT])
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    counts = {
        name: sum(p.startswith(f"/meshcat/{name}/visuals/") for p in objects)
        for name in ("teacher", "imitator")
    }
    expected = {
        name: meshcat_view.load_visual_model(load_robot(robot)).ngeoms
        for name, robot in (("teacher", "talos"), ("imitator", "g1"))
    }
    assert counts == expected  # every mesh of both robots


def test_page_animates_every_mesh_over_the_motions(page) -> None:
    commands = page_commands(page.read_text())
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    assert animation["options"]["play"] is False  # the page opens on the frame asked
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    assert sorted(clips) == sorted(p for p in objects if "/visuals/" in p)
    keyframes = int(3.0 * meshcat_view.ANIMATION_FPS) + 1  # 3 s, both motions
    for clip in clips.values():
        assert clip["fps"] == pytest.approx(meshcat_view.ANIMATION_FPS)
        assert {t["name"] for t in clip["tracks"]} == {".position", ".quaternion"}
        assert all(len(t["keys"]) == keyframes for t in clip["tracks"])
    # keyframe 0 is the pose the page shows: the static transform of the same mesh
    transforms = {c["path"]: c for c in commands if c["type"] == "set_transform"}
    for path, clip in clips.items():
        (position,) = [t for t in clip["tracks"] if t["name"] == ".position"]
        np.testing.assert_allclose(position["keys"][0]["value"], translation(transforms[path]))
    # the teacher's gripper reaches; the imitator's right hand rises and comes back down
    hand = next(p for p in clips if p.startswith("/meshcat/teacher/") and "gripper_left" in p)
    (track,) = [t for t in clips[hand]["tracks"] if t["name"] == ".position"]
    moved = np.array(track["keys"][-1]["value"]) - np.array(track["keys"][0]["value"])
    assert np.linalg.norm(moved) > 0.05


@pytest.mark.parametrize("scale", [(1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (0.005, 0.009, 0.006)])
def test_animation_poses_are_what_three_js_decomposes(scale) -> None:
    seed = 3
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    matrix = placement.homogeneous
    matrix[:3, :3] *= scale  # as pinocchio's visualiser scales a mesh
    position, (x, y, z, w) = _three_js_pose(matrix)
    # three.js Matrix4.decompose keeps |columns| as the scale, x negated if det < 0, and
    # compose rebuilds R · diag(scale): the pose must give back the matrix with that scale
    kept = np.linalg.norm(matrix[:3, :3], axis=0) * [np.sign(np.linalg.det(matrix[:3, :3])), 1, 1]
    rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation @ np.diag(kept), matrix[:3, :3], atol=1e-12)
    np.testing.assert_allclose(position, placement.translation)


def test_missing_meshcat_names_the_view_extras(monkeypatch, pair, tmp_path, capsys) -> None:
    real = meshcat_view.importlib.import_module

    def without_meshcat(name: str, *args, **kwargs):
        if name == "meshcat" or name.startswith("meshcat."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(meshcat_view.importlib, "import_module", without_meshcat)
    with pytest.raises(OptionalDependencyError, match=r"pip install 'sotseq\[view\]'"):
        meshcat_view.require_meshcat()
    code = main(["view", str(pair[0]), "--html", str(tmp_path / "page.html")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "needs meshcat" in err and "sotseq[view]" in err


def test_frame_outside_the_motion_is_one_line(pair, tmp_path, capsys) -> None:
    code = main(["view", str(pair[0]), "--html", str(tmp_path / "p.html"), "--frame", "601"])
    err = capsys.readouterr().err
    assert code == 2 and "frame 601 is outside the motion's frames 0–600" in err
    assert not (tmp_path / "p.html").exists()


def test_a_busy_port_is_a_view_error_and_a_closed_server_frees_its_port() -> None:
    port = free_port()
    with meshcat_view.MeshcatServer(port) as server:
        assert server.web_url == f"http://127.0.0.1:{port}/static/"
        with pytest.raises(
            ViewError, match=f"cannot serve the meshcat view on 127.0.0.1, port {port}"
        ):
            meshcat_view.MeshcatServer(port)
    with meshcat_view.MeshcatServer(port) as again:  # the port and the thread are released
        assert httpx.get(again.web_url, timeout=5).status_code == 200


def test_live_view_serves_both_robots_and_plays_them(pair, capsys) -> None:
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    port = free_port()
    codes: list[int] = []
    argv = ["view", str(pair[0]), str(pair[1]), "--port", str(port), "--seconds", "4"]
    command = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    command.start()
    deadline = time.monotonic() + 30
    while True:  # the page is served from the start (the scene loads meanwhile)
        try:
            page = httpx.get(f"http://127.0.0.1:{port}/static/", timeout=1)
            break
        except httpx.TransportError:
            assert time.monotonic() < deadline, "the meshcat server did not start"
            time.sleep(0.1)
    assert page.status_code == 200 and "MeshCat" in page.text
    messages: list[dict[str, Any]] = []
    with connect(f"ws://127.0.0.1:{port}/", open_timeout=10, max_size=None) as socket:
        while command.is_alive() and len(_poses(messages, "gripper_left")) < 10:
            try:
                messages.append(umsgpack.unpackb(socket.recv(timeout=0.2)))
            except TimeoutError:
                continue
            except ConnectionClosed:  # the command ended
                break
    command.join(timeout=30)
    assert codes == [0]
    assert f"meshcat view: http://127.0.0.1:{port}/static/ (for 4 s)" in capsys.readouterr().out
    objects = {m["path"] for m in messages if m["type"] == "set_object"}
    for name in ("teacher", "imitator"):
        assert any(p.startswith(f"/meshcat/{name}/visuals/") for p in objects), name
    assert len(_poses(messages, "gripper_left")) >= 10  # the teacher's reaching hand moves


def _poses(messages: list[dict[str, Any]], part: str) -> set[tuple[float, ...]]:
    """The different placements the messages gave the teacher's first mesh named ``part``."""
    paths = sorted(m["path"] for m in messages if m["type"] == "set_object" and part in m["path"])
    return {
        tuple(m["matrix"])
        for m in messages
        if paths and m["type"] == "set_transform" and m["path"] == paths[0]
    }


def robot_pixels(screenshot: np.ndarray) -> np.ndarray:
    """Pixels of the robots: unlike their row's background (meshcat's vertical gradient and
    horizontal grid lines give each row one colour), in blobs thicker than a grid line; below
    meshcat's controls bar."""
    background = np.median(screenshot, axis=1, keepdims=True)
    unlike = np.abs(screenshot - background).sum(axis=-1) > 60
    unlike[:40] = False  # the "Open Controls" bar
    return ndimage.binary_erosion(unlike, structure=np.ones((5, 5), dtype=bool))


@pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (apt-get install chromium)")
def test_browser_shows_both_robots_apart(page, tmp_path) -> None:
    shot = tmp_path / "page.png"
    width, height = SCREEN
    result = subprocess.run(
        [
            str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
            "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            f"--window-size={width},{height}", "--virtual-time-budget=5000",
            f"--screenshot={shot}", page.resolve().as_uri(),
        ],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert shot.exists(), result.stderr[-2000:]
    screenshot = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    assert screenshot.shape == (height, width, 3)
    robots = robot_pixels(screenshot)
    columns = np.nonzero(robots)[1]
    left, right = columns[columns < width // 2], columns[columns >= width // 2]
    print(f"{shot}: robot pixels {left.size} left, {right.size} right of {robots.size}")
    assert left.size > 3000 and right.size > 1500  # Talos, then the smaller G1
    # two robots, apart: a gap of background between them, nothing at the sides
    assert not robots[:, width // 2 - 10 : width // 2 + 10].any()
    assert not robots[:, : width // 8].any() and not robots[:, -width // 8 :].any()

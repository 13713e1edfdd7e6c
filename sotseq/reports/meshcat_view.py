"""A browser view of motions side by side: one robot per motion in one meshcat scene.

Each motion's robot is drawn with its meshes by pinocchio's ``MeshcatVisualizer`` (visual
model from the URDF, meshes from example-robot-data), under its own root node (``teacher``,
``imitator``). The first robot stands where its motion puts it; each next one is moved
:data:`IMITATOR_OFFSET` along +y, so it stands at the teacher's left, to the right of the
picture as the camera looks at their fronts (robots face +x). The motions share one clock: a
shorter one holds its last frame.

meshcat 0.3 orbits its camera about the world origin; the scene is shifted to put the point
between the robots at :data:`LOOK_HEIGHT` there, the ground grid with it.

The view is served by meshcat's ZMQ/websocket bridge, run on 127.0.0.1 by a thread of this
process (:class:`MeshcatServer`): :meth:`MotionScene.play` moves the robots in the browsers
connected, :meth:`MotionScene.static_html` gives a self-contained page of the scene that
plays the motions from meshcat's controls (Open Controls → Animations → play).

meshcat is optional (the ``view`` extras); :func:`require_meshcat` says how to install it.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib
import io
import logging
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.errors import MotionError, OptionalDependencyError, RobotDataError, ViewError
from sotseq.motion import Motion
from sotseq.reports.animation import frame_indices, frame_times
from sotseq.robots.model import RobotModel, load_robot, robot_data_dir

logger = logging.getLogger(__name__)

IMITATOR_OFFSET = 1.2  # [m] along +y from one robot to the next
LOOK_HEIGHT = 0.8  # [m] above the ground, the height the camera looks at
CAMERA_OFFSET = (2.6, 0.0, 0.4)  # [m] camera from the point looked at: in front, above
PLAY_FPS = 30.0  # [updates/s] while playing
PAUSE = 0.5  # [s] on the last frame before playing again
ANIMATION_FPS = 30.0  # [frames/s] of the page's animation, at most
MAX_ANIMATION_FRAMES = 300  # keyframes of the page's animation at most (three.js interpolates)
SERVER_START_TIMEOUT = 30.0  # [s]
FEATURE = "the browser view (sotseq view)"


def require_meshcat() -> ModuleType:
    """The ``meshcat`` module.

    Raises:
        OptionalDependencyError: meshcat is not installed (``pip install 'sotseq[view]'``).
    """
    try:
        with warnings.catch_warnings():  # meshcat 0.3 imports zmq.eventloop.ioloop, deprecated
            warnings.simplefilter("ignore", DeprecationWarning)
            return importlib.import_module("meshcat")
    except ImportError as exc:
        raise OptionalDependencyError("meshcat", FEATURE, str(exc), extra="view") from exc


def load_visual_model(robot: RobotModel) -> pin.GeometryModel:
    """The visual geometry of ``robot`` from its URDF, meshes resolved in example-robot-data
    (``package://example-robot-data/robots/...``) or beside the URDF.

    Raises:
        RobotDataError: a mesh cannot be found or read.
    """
    folders = [robot.urdf_path.parent, robot.urdf_path.parent.parent]
    with contextlib.suppress(RobotDataError):  # a user URDF needs no example-robot-data
        data = robot_data_dir()
        folders = [data.parent.parent, data, *folders]
    try:
        return pin.buildGeomFromUrdf(
            robot.model,
            str(robot.urdf_path),
            pin.GeometryType.VISUAL,
            package_dirs=[str(f) for f in folders],
        )
    except (RuntimeError, ValueError) as exc:
        raise RobotDataError(f"cannot load the meshes of {robot.name}: {exc}") from exc


class MeshcatServer:
    """meshcat's ZMQ/websocket bridge on 127.0.0.1, run by a daemon thread of this process.

    Attributes:
        zmq_url: where :class:`meshcat.Visualizer` sends its commands.
        web_url: the page a browser opens.

    Use as a context manager, or :meth:`close` it.
    """

    def __init__(self, port: int | None = None) -> None:
        """``port``: of the web page (default: the first free from 7000)."""
        require_meshcat()
        self._ready = threading.Event()
        self._failure: BaseException | None = None
        self._bridge: Any = None
        self._thread = threading.Thread(
            target=self._serve, args=(port,), name="meshcat-server", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(SERVER_START_TIMEOUT):
            raise ViewError(f"the meshcat server did not start in {SERVER_START_TIMEOUT:g} s")
        if self._failure is not None:
            where = f"port {port}" if port else "a free port"
            raise ViewError(
                f"cannot serve the meshcat view on 127.0.0.1, {where}: {self._failure}"
            ) from self._failure
        bridge: Any = self._bridge
        self.zmq_url: str = bridge.zmq_url
        self.web_url: str = bridge.web_url

    def _serve(self, port: int | None) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._bridge = _local_bridge_class()(host="127.0.0.1", port=port)
        except Exception as exc:  # reported by __init__, in the caller's thread
            self._failure = exc
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            self._bridge.run()
        finally:
            self._bridge.zmq_socket.close(linger=0)
            self._bridge.ioloop.close(all_fds=True)

    def close(self) -> None:
        """Stop serving and wait for the thread to end."""
        if self._bridge is not None and self._thread.is_alive():
            self._bridge.ioloop.add_callback(self._bridge.ioloop.stop)
            self._thread.join(timeout=10)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


@functools.cache
def _local_bridge_class() -> type:
    """meshcat's bridge, its web page served on 127.0.0.1 only (tornado's default is every
    interface)."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LocalBridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()
            app.listen = functools.partial(app.listen, address="127.0.0.1")
            return app

    return LocalBridge


@dataclass
class RobotView:
    """One motion in the scene: its robot's visualiser under the node ``name``, moved by
    ``offset: (3,)`` [m]."""

    name: str
    motion: Motion
    robot: RobotModel
    visualizer: Any  # pinocchio.visualize.MeshcatVisualizer
    offset: np.ndarray

    @property
    def root(self) -> np.ndarray:
        """``(3,)`` [m] where the root stands on frame 0, offset included."""
        if not self.robot.has_free_flyer:
            return self.offset
        return np.asarray(self.motion.q[0, :3]) + self.offset

    def show(self, time: float) -> None:
        """Place the robot as its motion has it at ``time`` [s] (its last frame past the end)."""
        frame = int(frame_indices(self.motion, np.array([time]))[0])
        self.visualizer.display(self.motion.q[frame])


def _node_names(count: int) -> list[str]:
    return ["teacher", "imitator"][:count] if count <= 2 else [f"motion_{i}" for i in range(count)]


def _three_js_pose(matrix: np.ndarray) -> tuple[list[float], list[float]]:
    """Position ``(3,)`` and quaternion ``(x, y, z, w)`` three.js decomposes a scaled placement
    ``matrix: (4, 4)`` into (``Matrix4.decompose``: a negative determinant flips the x scale);
    the scale it keeps from the scene's ``set_transform``."""
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    if np.linalg.det(matrix[:3, :3]) < 0:
        scale[0] = -scale[0]
    rotation = matrix[:3, :3] / scale
    quaternion = pin.Quaternion(rotation).coeffs()  # x, y, z, w
    return [float(v) for v in matrix[:3, 3]], [float(v) for v in quaternion]


class MotionScene:
    """The motions' robots side by side in one meshcat scene.

    Attributes:
        views: one :class:`RobotView` per motion, left to right in the picture.
        duration: [s] of the longest motion.
    """

    def __init__(self, motions: Sequence[Motion], server: MeshcatServer) -> None:
        """Load every robot's meshes into the scene ``server`` serves, shown on frame 0.

        Raises:
            MotionError: no motion, or one without frames.
            RobotDataError, UnknownRobotError: a robot or its meshes cannot be loaded.
        """
        meshcat = require_meshcat()
        from pinocchio.visualize import MeshcatVisualizer

        if not motions:
            raise MotionError("no motion to view")
        for motion in motions:
            if motion.n_frames == 0:
                raise MotionError(f"a motion of {motion.robot} is empty: no frames to view")
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
            self.viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        self.duration = max(m.duration for m in motions)
        self.views: list[RobotView] = []
        for k, (name, motion) in enumerate(zip(_node_names(len(motions)), motions, strict=True)):
            robot = load_robot(motion.robot)
            visualizer = MeshcatVisualizer(robot.model, None, load_visual_model(robot))
            visualizer.initViewer(viewer=self.viewer)
            visualizer.loadViewerModel(rootNodeName=name)
            offset = np.array([0.0, k * IMITATOR_OFFSET, 0.0])
            self.viewer[name].set_transform(pin.SE3(np.eye(3), offset).homogeneous)
            self.views.append(RobotView(name, motion, robot, visualizer, offset))
            logger.info("%s: %s, %d frames", name, motion.robot, motion.n_frames)
        self._aim_camera()
        self.show(0.0)

    def _aim_camera(self) -> None:
        """Shift the scene to put the point between the robots' roots (frame 0), at
        :data:`LOOK_HEIGHT`, at the origin the camera orbits; look at it from the front."""
        middle = np.mean([view.root for view in self.views], axis=0)
        shift = np.array([-middle[0], -middle[1], -LOOK_HEIGHT])
        self.viewer.set_transform(pin.SE3(np.eye(3), shift).homogeneous)
        self.viewer["/Grid"].set_transform(pin.SE3(np.eye(3), shift * [0, 0, 1]).homogeneous)
        self.viewer["/Axes"].set_property("visible", False)
        x, y, z = CAMERA_OFFSET  # the camera node is three.js Y-up: (x, z, −y) of the world
        self.viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    def show(self, time: float) -> None:
        """Show every motion at ``time`` [s] from its start."""
        for view in self.views:
            view.show(time)

    def show_frame(self, frame: int) -> float:
        """Show the first motion's ``frame``, the others at its time; return the time [s].

        Raises:
            ViewError: no such frame.
        """
        first = self.views[0].motion
        if not 0 <= frame < first.n_frames:
            raise ViewError(f"frame {frame} is outside the motion's frames 0–{first.n_frames - 1}")
        time = frame * first.dt
        self.show(time)
        return time

    def play(
        self,
        seconds: float | None = None,
        *,
        fps: float = PLAY_FPS,
        loop: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Play the motions in real time, again after :data:`PAUSE` when ``loop``, for
        ``seconds`` [s] in all (``None``: once without ``loop``, else until interrupted);
        return the updates sent."""
        period = self.duration + PAUSE
        start = clock()
        updates = 0
        while True:
            elapsed = clock() - start
            if seconds is not None and elapsed >= seconds:
                return updates
            if not loop and elapsed > self.duration:
                return updates
            self.show(min(elapsed % period if loop else elapsed, self.duration))
            updates += 1
            sleep(max(0.0, start + updates / fps - clock()))

    def _animation(self) -> Any:
        """The motions as a meshcat animation: every geometry's pose on at most
        :data:`MAX_ANIMATION_FRAMES` keyframes over the longest motion, in real time."""
        from meshcat.animation import Animation

        motions = [v.motion for v in self.views]
        times = frame_times(motions, ANIMATION_FPS, MAX_ANIMATION_FRAMES)
        step = times[1] - times[0] if len(times) > 1 else 1.0 / ANIMATION_FPS
        animation = Animation(default_framerate=1.0 / step)
        for view in self.views:
            visualizer = view.visualizer
            model, data = visualizer.model, visualizer.data
            geometry, placements = visualizer.visual_model, visualizer.visual_data
            names = [
                visualizer.getViewerNodeName(g, pin.GeometryType.VISUAL)
                for g in geometry.geometryObjects
            ]
            scales = [g.meshScale for g in geometry.geometryObjects]
            for keyframe, q in enumerate(view.motion.q[frame_indices(view.motion, times)]):
                pin.forwardKinematics(model, data, q)
                pin.updateGeometryPlacements(model, data, geometry, placements)
                with animation.at_frame(self.viewer, keyframe) as frame:
                    for name, scale, oMg in zip(names, scales, placements.oMg, strict=True):
                        matrix = oMg.homogeneous.copy()
                        matrix[:3, :3] *= scale
                        position, quaternion = _three_js_pose(matrix)
                        frame[name].set_property("position", "vector3", position)
                        frame[name].set_property("quaternion", "quaternion", quaternion)
        return animation

    def static_html(self, frame: int = 0, animated: bool = True) -> str:
        """A self-contained page of the scene showing the first motion's ``frame`` (and the
        others at its time); with ``animated``, meshcat's controls play the motions."""
        self.show_frame(frame)
        if animated and self.duration > 0:
            self.viewer.set_animation(self._animation(), play=False)
        html: str = self.viewer.static_html()
        return html

    def close(self) -> None:
        """Close the connection to the server."""
        self.viewer.window.zmq_socket.close(linger=0)

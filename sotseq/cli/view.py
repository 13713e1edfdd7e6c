"""Look at motions: ``view`` shows a teacher motion and its imitation side by side.

``--gif`` writes their stick figures (matplotlib, no browser); ``--html`` a self-contained
meshcat page of the robots, which plays them from its controls; with neither, a meshcat
server on 127.0.0.1 plays them in a browser until Ctrl-C (or ``--seconds``). meshcat is the
``view`` extras.
"""

from __future__ import annotations

import argparse
import time
import webbrowser
from pathlib import Path

from sotseq.cli.options import DURATION, bounded
from sotseq.cli.output import console, print_written
from sotseq.io.atomic import atomic_write
from sotseq.io.motion_files import read_motion
from sotseq.motion import Motion
from sotseq.reports.animation import DEFAULT_FPS, MAX_FRAMES, animate, check_animation_path
from sotseq.reports.meshcat_view import MeshcatServer, MotionScene

WEB_PORT = bounded(int, 1, 65_535)
FRAME = bounded(int, 0, 10**9)
FPS = bounded(int, 1, 100, "frames/s")
FRAMES = bounded(int, 1, 10_000)


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``view``."""
    view = commands.add_parser(
        "view", help="look at a motion and its imitation side by side (GIF, browser)"
    )
    view.add_argument("motion", help="the teacher's motion file")
    view.add_argument("imitated", nargs="?", default=None, help="the imitator's motion file")
    view.add_argument(
        "--gif",
        "--animation",
        dest="animation",
        default=None,
        help="write stick figures to this .gif (.mp4 with ffmpeg) instead of serving",
    )
    view.add_argument("--fps", type=FPS, default=DEFAULT_FPS, help="[frames/s] of the animation")
    view.add_argument(
        "--max-frames",
        type=FRAMES,
        default=MAX_FRAMES,
        help="frames of the animation at most (a longer motion is subsampled)",
    )
    view.add_argument(
        "--html", default=None, help="write a self-contained meshcat page instead of serving"
    )
    view.add_argument(
        "--frame", type=FRAME, default=None, help="show this frame of MOTION still (default: play)"
    )
    view.add_argument(
        "--port",
        type=WEB_PORT,
        default=None,
        help="of the page (default: the first free from 7000)",
    )
    view.add_argument("--open", action="store_true", help="open the page in a web browser")
    view.add_argument(
        "--seconds", type=DURATION, default=None, help="[s] to serve, then exit (default: Ctrl-C)"
    )
    view.set_defaults(run=_cmd_view)


def _cmd_view(args: argparse.Namespace) -> int:
    if args.animation:
        check_animation_path(args.animation)  # before reading anything
    paths = [args.motion] + ([args.imitated] if args.imitated else [])
    motions = [read_motion(path) for path in paths]
    roles = ["teacher", "imitator"] if len(paths) == 2 else ["motion"]
    for role, path, motion in zip(roles, paths, motions, strict=True):
        console.print(
            f"{role}: {path} ({motion.robot}, {motion.n_frames} frames, {motion.duration:.2f} s)",
            highlight=False,
        )
    if args.animation:
        titles = [f"{role}: {Path(path).name}" for role, path in zip(roles, paths, strict=True)]
        written = animate(
            motions, args.animation, fps=args.fps, titles=titles, max_frames=args.max_frames
        )
        print_written(written)
    if args.html:
        _write_page(motions, args)
    if not (args.animation or args.html):
        _serve(motions, args)
    return 0


def _write_page(motions: list[Motion], args: argparse.Namespace) -> None:
    with MeshcatServer() as server:
        scene = MotionScene(motions, server)
        try:
            page = scene.static_html(args.frame or 0)
        finally:
            scene.close()
    with atomic_write(args.html, "w") as handle:
        handle.write(page)
    print_written(args.html)
    if args.open:
        webbrowser.open(Path(args.html).resolve().as_uri())


def _serve(motions: list[Motion], args: argparse.Namespace) -> None:
    """Serve the scene until Ctrl-C or ``--seconds``: still on ``--frame``, else playing."""
    with MeshcatServer(args.port) as server:
        scene = MotionScene(motions, server)
        try:
            if args.frame is not None:
                scene.show_frame(args.frame)
            until = f"for {args.seconds:g} s" if args.seconds else "until Ctrl-C"
            console.print(f"meshcat view: {server.web_url} ({until})", highlight=False)
            if args.open:
                webbrowser.open(server.web_url)
            if args.frame is not None:
                _wait(args.seconds)
            else:
                scene.play(args.seconds)
        except KeyboardInterrupt:
            console.print("stopped")
        finally:
            scene.close()


def _wait(seconds: float | None) -> None:
    if seconds is not None:
        time.sleep(seconds)
        return
    while True:
        time.sleep(3600)

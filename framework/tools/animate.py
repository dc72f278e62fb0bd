"""``pinrl-animate``: the learned controller, replayed in 3-D (HTML) and as a 2-D side view (GIF).

``pinrl-animate <run dir> [--seconds 10] [--member i] [--out DIR]`` rolls out member i's
deterministic policy (no noise, no learning) from the robot's initial state on the
Pinocchio env, then writes into ``--out`` (default ``<run dir>/animation``):

- ``animation.html``: Pinocchio's MeshcatVisualizer with the robot's URDF visuals (meshes
  resolved through its package directories), animated with meshcat's animation API and
  saved with ``static_html()``: three.js inline, it opens offline in any browser;
- ``animation.gif``: a matplotlib side view of the same motion (joints, links, primitive
  shapes in their URDF colours) for readers without a browser.

A failure re-initialises the robot, as in training; the GIF's title counts them.
The meshcat server subprocess this command starts is always terminated before it returns.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import math
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from framework.atomic import commit
from framework.robot import Robot
from framework.tools.cli import CommandParser, UsageError, run_command
from framework.tools.loaded_run import (
    LoadedRun,
    Rollout,
    check_member,
    closed_loop,
    joint_units,
    load_run,
    member_policy,
)

PROG = "pinrl-animate"
HTML_FPS = 30
GIF_FPS = 25
"""GIF frame delays are whole centiseconds: 25 fps is exactly 4 cs per frame."""


# --- geometry ---------------------------------------------------------------------------------
@dataclass
class Geometry:
    """The robot's model with its visual and collision GeometryModels."""

    model: pin.Model
    visual: pin.GeometryModel
    collision: pin.GeometryModel


def robot_geometry(robot: Robot) -> Geometry:
    """Visual and collision models of a robot, from its own ``geometry_models()`` or its URDF.

    A robot may return ``(visual, collision)`` from ``geometry_models()``; otherwise
    ``robot.cfg.urdf`` is parsed, with ``package://`` meshes searched in
    ``robot.package_dirs`` if set, else in the URDF's folder and the one above it.
    """
    model = robot.model
    custom = robot.geometry_models()
    if custom is not None:
        return Geometry(model, *custom)
    urdf = getattr(robot.cfg, "urdf", None)
    if not urdf or not Path(urdf).is_file():
        raise UsageError(
            f"robot {robot.cfg.name!r} has no URDF file (robot.urdf={urdf!r}); "
            "allowed: a robot with robot.urdf or a geometry_models() method"
        )
    here = Path(urdf).resolve().parent
    dirs = [str(d) for d in robot.package_dirs or [here, here.parent]]
    visual = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL, package_dirs=dirs)
    collision = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.COLLISION, package_dirs=dirs
    )
    return Geometry(model, visual, collision)


def frame_indices(rollout: Rollout, fps: float) -> np.ndarray:
    """Indices of the rollout's states shown at ``fps`` frames per second."""
    duration = (len(rollout.q) - 1) * rollout.dt
    times = np.arange(0.0, duration + 1e-9, 1.0 / fps)
    return np.minimum(np.round(times / rollout.dt).astype(int), len(rollout.q) - 1)


# --- 3-D: meshcat -----------------------------------------------------------------------------
@contextlib.contextmanager
def meshcat_viewer():
    """A meshcat Visualizer with its own server subprocess, terminated on exit."""
    import meshcat

    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the server's URL
        vis = meshcat.Visualizer()
    window = vis.window
    try:
        yield vis
    finally:
        proc = window.server_proc
        if proc is not None and proc.poll() is None:
            proc.kill()
        if proc is not None:
            proc.wait()
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()
        window.zmq_socket.close(linger=0)


def camera_distance(geom: Geometry, qs: np.ndarray) -> float:
    """Largest distance of a visual's origin from the world origin over the frames (≥ 0.5 m)."""
    data, gdata = geom.model.createData(), geom.visual.createData()
    reach = 0.5
    for q in qs[:: max(1, len(qs) // 50)]:
        pin.forwardKinematics(geom.model, data, q)
        pin.updateGeometryPlacements(geom.model, data, geom.visual, gdata)
        for m in gdata.oMg:
            reach = max(reach, float(np.linalg.norm(m.translation)))
    return reach


def html_animation(geom: Geometry, qs: np.ndarray, fps: float) -> str:
    """Self-contained HTML (meshcat ``static_html``) playing configurations ``qs`` at ``fps``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # meshcat 0.3.2 imports zmq.eventloop
        import meshcat.animation
        from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(geom.model, geom.collision, geom.visual)
    with meshcat_viewer() as vis, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # unsupported geometry: skipped, not fatal
        viz.initViewer(viewer=vis)
        viz.loadViewerModel()
        viz.setBackgroundColor("gray")
        reach = camera_distance(geom, qs)
        # side view along +y (x to the right, z up); meshcat's camera frame is y-up
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [0.0, 0.35 * reach, 2.0 * reach]
        )
        viz.display(qs[0])
        anim = meshcat.animation.Animation(default_framerate=fps)
        for i, q in enumerate(qs):
            with anim.at_frame(vis, i) as frame:
                viz.viewer = frame  # display() then writes key frames instead of commands
                viz.display(q)
        viz.viewer = vis
        vis.set_animation(anim, play=True, repetitions=1)
        return vis.static_html()


# --- 2-D: matplotlib --------------------------------------------------------------------------
def _turn(o, a, b) -> float:
    """z of (a − o) × (b − o): > 0 for a left turn."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 12)))
    if len(pts) < 3:
        return np.array(pts)

    def half(seq):
        """One chain of the hull: the points of ``seq`` that turn left."""
        out: list = []
        for p in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def side_axes(geom: Geometry, qs: np.ndarray) -> tuple[int, int]:
    """World axes (horizontal, vertical) of the side view: z up, and x or y, whichever the
    bodies move along more over the rollout (their extent breaks a tie: a robot at rest)."""
    data, gdata = geom.model.createData(), geom.visual.createData()
    frames = []
    for q in qs[:: max(1, len(qs) // 50)]:
        pin.forwardKinematics(geom.model, data, q)
        pin.updateFramePlacements(geom.model, data)
        pin.updateGeometryPlacements(geom.model, data, geom.visual, gdata)
        frames.append(
            [m.translation.copy() for m in gdata.oMg] + [f.translation.copy() for f in data.oMf]
        )
    pts = np.array(frames)  # [T, points, 3]
    motion = np.ptp(pts, axis=0).mean(axis=0)
    if abs(motion[0] - motion[1]) < 1e-9:
        motion = np.ptp(pts.reshape(-1, 3), axis=0)
    return (1 if motion[1] > motion[0] else 0), 2


def gif_animation(
    geom: Geometry, rollout: Rollout, indices: np.ndarray, fps: float, title: str, path: Path
) -> None:
    """Write a GIF side view of the rollout's states ``indices``.

    matplotlib draws the static axes once and blits the moving artists on it per frame;
    Pillow quantizes every frame to the first frame's palette and writes the GIF.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    model, visual = geom.model, geom.visual
    data, gdata = model.createData(), visual.createData()
    qs = rollout.q.numpy()
    plane = side_axes(geom, qs[indices])
    reach = camera_distance(geom, qs[indices]) * 1.15
    fig, ax = plt.subplots(figsize=(4, 4), dpi=80)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[plane[0]]} (m)")
    ax.set_ylabel(f"{'xyz'[plane[1]]} (m)")
    ax.axhline(0.0, color="0.85", lw=0.8, zorder=0)
    pts_per_m = 0.75 * 4 * 72 / (2 * reach)  # the axes span about 75 % of a 4-inch figure
    bones = [
        ax.plot([], [], "-o", color="0.3", lw=1.5, ms=4, zorder=4, animated=True)[0]
        for _ in range(1, model.njoints)
    ]
    shapes = [_GeometryArtist(ax, obj, pts_per_m) for obj in visual.geometryObjects]
    heading = ax.set_title("", fontsize=8, animated=True)
    moving = [*(a for s in shapes for a in s.artists), *bones, heading]
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    failures = np.array(rollout.failure_steps, dtype=int)
    u = rollout.u.numpy()
    units = [un.replace("*", "·") for un in joint_units(geom.model)[2]]
    frames = []
    for idx in indices:
        pin.forwardKinematics(model, data, qs[idx])
        pin.updateGeometryPlacements(model, data, visual, gdata)
        for j, bone in enumerate(bones, start=1):  # the skeleton: parent joint → joint
            a, b = data.oMi[model.parents[j]].translation, data.oMi[j].translation
            bone.set_data([a[plane[0]], b[plane[0]]], [a[plane[1]], b[plane[1]]])
        for g, shape in enumerate(shapes):
            shape.update(gdata.oMg[g], data.oMi[visual.geometryObjects[g].parentJoint], plane)
        torque = ", ".join(f"{x:+.2f} {un}" for x, un in zip(u[min(idx, len(u) - 1)], units))
        n = int((failures < idx).sum())
        heading.set_text(f"{title}\nt = {idx * rollout.dt:5.2f} s   u = {torque}   failures: {n}")
        fig.canvas.restore_region(background)
        for artist in moving:
            ax.draw_artist(artist)
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()))
    plt.close(fig)
    palette = frames[0].quantize(colors=255)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    delay = round(1000 / fps)
    frames[0].save(
        path, format="GIF", save_all=True, append_images=frames[1:], duration=delay, loop=0
    )


class _GeometryArtist:
    """One visual in its URDF colour: cylinder/capsule as a thick segment, sphere, box, or a dot."""

    def __init__(self, ax, obj: pin.GeometryObject, pts_per_m: float):
        from matplotlib.patches import Circle, Polygon

        self.geo = obj.geometry
        self.kind = type(self.geo).__name__
        color = tuple(float(c) for c in obj.meshColor)
        style = {"color": color, "animated": True}
        if self.kind in ("Cylinder", "Capsule"):
            lw = max(1.0, 2 * self.geo.radius * pts_per_m)
            (self.line,) = ax.plot([], [], lw=lw, solid_capstyle="butt", zorder=2, **style)
            self.artists = [self.line]
        elif self.kind == "Sphere":
            self.patch = ax.add_patch(Circle((0, 0), self.geo.radius, zorder=3, **style))
            self.artists = [self.patch]
        elif self.kind == "Box":
            self.patch = ax.add_patch(Polygon(np.zeros((3, 2)), zorder=2, **style))
            self.artists = [self.patch]
        else:  # meshes and other shapes: their origin, tied to the joint that carries them
            (self.line,) = ax.plot([], [], "-", lw=2, zorder=2, **style)
            (self.dot,) = ax.plot([], [], "o", ms=5, zorder=3, **style)
            self.artists = [self.line, self.dot]

    def update(self, placement: pin.SE3, joint: pin.SE3, plane: tuple[int, int]) -> None:
        """Move the artist to the visual's world placement, projected on ``plane``."""
        h, v = plane
        centre = placement.translation
        if self.kind in ("Cylinder", "Capsule"):
            axis = placement.rotation[:, 2] * self.geo.halfLength
            a, b = centre - axis, centre + axis
            self.line.set_data([a[h], b[h]], [a[v], b[v]])
        elif self.kind == "Sphere":
            self.patch.set_center((centre[h], centre[v]))
        elif self.kind == "Box":
            signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            world = centre + (signs * self.geo.halfSide) @ placement.rotation.T
            self.patch.set_xy(_hull(world[:, [h, v]]))
        else:
            o = joint.translation
            self.line.set_data([o[h], centre[h]], [o[v], centre[v]])
            self.dot.set_data([centre[h]], [centre[v]])


# --- the command ------------------------------------------------------------------------------
def animate(run: LoadedRun, member: int, seconds: float, out: Path) -> tuple[Rollout, list[Path]]:
    """Roll out member ``member`` for ``seconds`` and write animation.html and animation.gif."""
    rollout = closed_loop(run, member_policy(run, member), seconds)
    geom = robot_geometry(run.robot)
    qs = rollout.q.numpy()
    title = f"{run.cfg.robot.name}, seed {run.seed_of(member)}: learned policy, no noise"
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    html_tmp, gif_tmp = out / ".animation.tmp.html", out / ".animation.tmp.gif"
    try:
        html = html_animation(geom, qs[frame_indices(rollout, HTML_FPS)], HTML_FPS)
        html_tmp.write_text(html, encoding="utf-8")
        gif_animation(geom, rollout, frame_indices(rollout, GIF_FPS), GIF_FPS, title, gif_tmp)
        return rollout, commit({out / "animation.html": html_tmp, out / "animation.gif": gif_tmp})
    finally:
        html_tmp.unlink(missing_ok=True)
        gif_tmp.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()  # a failed animation leaves no empty directory behind


def parser() -> argparse.ArgumentParser:
    """The command line of pinrl-animate."""
    p = CommandParser(
        prog=PROG, description="Animate a trained controller: 3-D HTML and a 2-D GIF."
    )
    p.add_argument("run_dir", type=Path, help="a run directory written by pinrl-train")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds (default 10)")
    p.add_argument("--member", type=int, default=0, help="batch member to animate (default 0)")
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default: <run dir>/animation)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-animate``; returns the exit status (0, or 2 on bad input)."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise UsageError(f"--seconds={args.seconds} is invalid; allowed: 0 < seconds ≤ 3600")
    if importlib.util.find_spec("meshcat") is None:
        raise UsageError("the meshcat package is missing; allowed: pip install 'pinrl[animate]'")
    run = load_run(args.run_dir)
    member = check_member(run, args.member)
    member_policy(run, member)  # refuses learners without a deterministic policy
    robot_geometry(run.robot)  # refuses robots without geometry, before writing
    name = "animation" if member == 0 else f"animation_member{member}"
    out = args.out or run.run_dir / name
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out={str(out)!r} is a file; allowed: a directory")
    rollout, paths = animate(run, member, args.seconds, out)
    times = [f"{(k + 1) * rollout.dt:.2f}" for k in rollout.failure_steps]
    failed = f"{len(times)} failure(s) at t = {', '.join(times)} s" if times else "no failure"
    print(
        f"{PROG}: {run.cfg.robot.name} seed {run.seed_of(member)} (member {member}), "
        f"{args.seconds:g} s, {failed} → {', '.join(str(p) for p in paths)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``pinrl-animate``: the learned controller, replayed in 3-D (HTML) and as a 2-D side view (GIF).

``pinrl-animate <run dir> [--seconds 10] [--member i] [--out DIR]`` rolls out member i's
deterministic policy (no noise, no learning) from the robot's initial state on the
Pinocchio env, then writes into ``--out`` (default ``<run dir>/animation``):

- ``animation.html``: Pinocchio's MeshcatVisualizer with the robot's URDF visuals (meshes
  resolved through its package directories), animated with meshcat's animation API and
  saved with ``static_html()``: three.js inline, it opens offline in any browser;
- ``animation.gif``: a matplotlib side view of the same motion (joints, links, primitive
  shapes in their URDF colours) for readers without a browser.

A failure re-initialises the robot, as in training; the GIF's title counts them. To watch one:
``--push DOF=P [--push-at 1]`` gives the robot a generalized impulse of P N·m·s (N·s on a
prismatic dof) on one velocity dof, and ``--after-failure S`` resets nothing at the first
failure: the loop goes on S s past it with the physics alone, then stops (a foot tipping:
``pinrl-animate RUN --push foot_pitch=5 --after-failure 0.4`` on leg_stand).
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
from pathlib import Path

import numpy as np
import pinocchio as pin
import torch

from framework.atomic import commit
from framework.robot import Robot, dof_names
from framework.tools.cli import CommandParser, UsageError, run_command
from framework.tools.loaded_run import (
    LoadedRun,
    Rollout,
    check_member,
    closed_loop,
    load_run,
    member_policy,
)
from framework.tools.side_view import Geometry, camera_distance, gif_animation

PROG = "pinrl-animate"
HTML_FPS = 30
GIF_FPS = 25
"""GIF frame delays are whole centiseconds: 25 fps is exactly 4 cs per frame."""


# --- geometry ---------------------------------------------------------------------------------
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


# --- the command ------------------------------------------------------------------------------
def animate(
    run: LoadedRun, member: int, seconds: float, out: Path, push=None, after_failure=None
) -> tuple[Rollout, list[Path]]:
    """Roll out member ``member`` for ``seconds`` and write animation.html and animation.gif
    (``push``, ``after_failure``: as :func:`framework.tools.loaded_run.closed_loop`)."""
    policy = member_policy(run, member)
    rollout = closed_loop(run, policy, seconds, push=push, after_failure=after_failure)
    geom = robot_geometry(run.robot)
    qs = rollout.q.numpy()
    title = f"{run.cfg.robot.name}, seed {run.seed_of(member)}: learned policy, no noise"
    if push is not None:
        title += f", pushed at {push[0]:g} s"
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    html_tmp, gif_tmp = out / ".animation.tmp.html", out / ".animation.tmp.gif"
    try:
        html = html_animation(geom, qs[frame_indices(rollout, HTML_FPS)], HTML_FPS)
        html_tmp.write_text(html, encoding="utf-8")
        dofs = run.robot.actuated_dofs.tolist()
        gif_animation(geom, rollout, frame_indices(rollout, GIF_FPS), GIF_FPS, title, gif_tmp, dofs)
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
    p.add_argument(
        "--push",
        metavar="DOF=P",
        default=None,
        help="a generalized impulse of P N·m·s (or N·s) on one velocity dof, e.g. "
        "leg_left_4_joint=4 (default: none)",
    )
    p.add_argument("--push-at", type=float, default=1.0, help="time of the push in s (default 1)")
    p.add_argument(
        "--after-failure",
        type=float,
        default=None,
        metavar="S",
        help="at the first failure reset nothing: go on S s with the physics alone (no failure "
        "test), then stop; shows a foot tip or a fall (default: reset, as in training)",
    )
    return p


def parse_push(text: str, robot: Robot, at: float, seconds: float) -> tuple[float, torch.Tensor]:
    """(t, p [nv]) of ``--push DOF=P --push-at t``; UsageError for a bad dof, size or time."""
    names = dof_names(robot.model).tolist()
    dof, _, size = text.partition("=")
    if dof not in names:
        raise UsageError(f"--push={text!r} names no velocity dof; allowed: {', '.join(names)}")
    try:
        value = float(size)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise UsageError(f"--push={text!r} has no finite size; allowed: DOF=<N·m·s>, e.g. {dof}=2")
    if not (math.isfinite(at) and 0 <= at < seconds):
        raise UsageError(
            f"--push-at={at} is invalid; allowed: 0 ≤ push-at < --seconds ({seconds:g})"
        )
    p = torch.zeros(robot.model.nv, dtype=torch.float64)
    p[names.index(dof)] = value
    return at, p


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-animate``; returns the exit status (0, or 2 on bad input)."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise UsageError(f"--seconds={args.seconds} is invalid; allowed: 0 < seconds ≤ 3600")
    if importlib.util.find_spec("meshcat") is None:
        raise UsageError("the meshcat package is missing; allowed: pip install 'pinrl[animate]'")
    after = args.after_failure
    if after is not None and not (math.isfinite(after) and 0 <= after <= args.seconds):
        raise UsageError(
            f"--after-failure={after} is invalid; allowed: 0 ≤ after-failure ≤ --seconds"
        )
    run = load_run(args.run_dir)
    member = check_member(run, args.member)
    push = None
    if args.push is not None:
        push = parse_push(args.push, run.robot, args.push_at, args.seconds)
    member_policy(run, member)  # refuses learners without a deterministic policy
    robot_geometry(run.robot)  # refuses robots without geometry, before writing
    name = "animation" if member == 0 else f"animation_member{member}"
    out = args.out or run.run_dir / name
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out={str(out)!r} is a file; allowed: a directory")
    rollout, paths = animate(run, member, args.seconds, out, push, after)
    times = [f"{(k + 1) * rollout.dt:.2f}" for k in rollout.failure_steps]
    failed = f"{len(times)} failure(s) at t = {', '.join(times)} s" if times else "no failure"
    if after is not None and times:
        failed += f", then {(len(rollout.q) - 1) * rollout.dt - float(times[0]):.2f} s past it"
    print(
        f"{PROG}: {run.cfg.robot.name} seed {run.seed_of(member)} (member {member}), "
        f"{args.seconds:g} s, {failed} → {', '.join(str(p) for p in paths)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

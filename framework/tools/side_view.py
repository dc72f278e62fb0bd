"""The 2-D side view of ``pinrl-animate``: a GIF of a rollout drawn with matplotlib.

The robot's joints as a skeleton and its visual primitives (boxes, cylinders, spheres) in
their URDF colours, projected on the vertical plane the motion spans most; the camera
distance is shared with the 3-D view.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from framework.tools.loaded_run import Rollout, joint_units


@dataclass
class Geometry:
    """The robot's model with its visual and collision GeometryModels."""

    model: pin.Model
    visual: pin.GeometryModel
    collision: pin.GeometryModel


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
    geom: Geometry,
    rollout: Rollout,
    indices: np.ndarray,
    fps: float,
    title: str,
    path: Path,
    actuated: list[int] | None = None,
) -> None:
    """Write a GIF side view of the rollout's states ``indices``; ``actuated``: the velocity
    dofs of the torques u (default: all), for their units.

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
    units = units if actuated is None else [units[i] for i in actuated]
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

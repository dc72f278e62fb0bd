"""pinrl-animate: an offline 3-D HTML that shows the robot moving, a GIF side view, no leftovers."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from framework.outputs import write_run
from framework.tools import animate
from framework.trainer import train
from tests.conftest import train_config

SECONDS = 4.0
CHROMIUM = shutil.which("chromium")
BLUE = np.array([0.2, 0.4, 0.8]) * 255  # the pendulum's link (robots/pendulum.urdf)
RED = np.array([0.8, 0.2, 0.2]) * 255  # its mass


def child_pids() -> set[int]:
    """Live (non-zombie) children of this test process, from /proc."""
    me, found = os.getpid(), set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
        except OSError:
            continue
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        if int(fields.get("PPid", "0")) == me and not fields.get("State", "").startswith("Z"):
            found.add(int(entry.name))
    return found


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A finished run of seed 19 (balances after ~32 s), written as pinrl-train would."""
    result = train(train_config("seed=19", "log.figures=false", "log.members=1"))
    path = tmp_path_factory.mktemp("seed19")
    write_run(result, path, {"robot": "pendulum", "learner": "rbf_actor_critic"})
    return path


@pytest.fixture(scope="module")
def animation(run_dir, tmp_path_factory) -> Path:
    """pinrl-animate of 4 s into a fresh directory; asserts no meshcat server is left running."""
    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to check for leftover processes")
    before = child_pids()
    out = tmp_path_factory.mktemp("anim") / "animation"
    assert animate.main([str(run_dir), "--seconds", str(SECONDS), "--out", str(out)]) == 0
    assert child_pids() - before == set()  # the meshcat server subprocess was terminated
    return out


def colour_mask(rgb: np.ndarray, colour: np.ndarray, tol: float = 60.0) -> np.ndarray:
    """Pixels within ``tol`` of ``colour`` after scaling out the lighting (hue match)."""
    px = rgb.astype(float)
    scale = (px @ colour) / (colour @ colour)  # shading: a darker or lighter copy of the colour
    return (np.linalg.norm(px - scale[..., None] * colour, axis=-1) < tol) & (scale > 0.5)


def screenshot(html: Path, png: Path, budget_ms: int, profile: Path) -> np.ndarray:
    """Headless Chromium's screenshot of ``html`` after ``budget_ms`` of virtual time, RGB."""
    cmd = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", "--window-size=800,600",
        f"--virtual-time-budget={budget_ms}", f"--screenshot={png}", html.resolve().as_uri(),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert png.exists(), proc.stderr[-2000:]
    return np.asarray(Image.open(png).convert("RGB"))


def scene_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static HTML (base64 msgpack data URIs)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_html_is_self_contained_and_animates_every_visual(animation):
    html = (animation / "animation.html").read_text(encoding="utf-8")
    assert "<script src=" not in html.replace(" ", "") and "http://" not in html.split("xhtml")[-1]
    cmds = scene_commands(html)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert objects >= {f"/meshcat/pinocchio/visuals/{n}" for n in ("base_0", "pole_0", "pole_1")}
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in anim["animations"]}
    mass = tracks["/meshcat/pinocchio/visuals/pole_1"]
    assert mass["fps"] == animate.HTML_FPS
    keys = next(t for t in mass["tracks"] if t["name"] == ".position")["keys"]
    assert len(keys) == SECONDS * animate.HTML_FPS + 1
    xs = [k["value"][0] for k in keys]
    assert xs[0] == pytest.approx(np.sin(0.011), abs=1e-9)  # starts at the initial state
    assert min(xs) < -0.1  # and moves: seed 19 settles near x ≈ −0.23 rad


def test_gif_shows_the_side_view_of_the_rollout(animation):
    gif = Image.open(animation / "animation.gif")
    assert gif.n_frames == SECONDS * animate.GIF_FPS + 1
    assert gif.info["duration"] == 1000 / animate.GIF_FPS
    gif.seek(gif.n_frames - 1)
    rgb = np.asarray(gif.convert("RGB"))
    assert colour_mask(rgb, BLUE).sum() > 200 and colour_mask(rgb, RED).sum() > 100


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_headless_chromium_shows_the_pendulum_moving(animation, tmp_path):
    html = animation / "animation.html"
    early = screenshot(html, tmp_path / "early.png", 200, tmp_path / "profile_early")
    late = screenshot(html, tmp_path / "late.png", int(SECONDS * 1000) + 500, tmp_path / "profile")
    assert late.shape == (600, 800, 3)
    blank = np.abs(late.astype(int) - late[0, 0]).sum(-1) < 30
    assert blank.mean() < 0.99  # not a uniform page
    for shot in (early, late):
        link, mass = colour_mask(shot, BLUE), colour_mask(shot, RED)
        assert link.sum() > 300 and mass.sum() > 200, (link.sum(), mass.sum())
        assert mass.nonzero()[0].mean() < link.nonzero()[0].mean()  # the mass is above the link
    x_early = colour_mask(early, RED).nonzero()[1].mean()
    x_late = colour_mask(late, RED).nonzero()[1].mean()
    assert x_late < x_early - 10  # it played: the mass moved left (x < 0) as in the rollout


@pytest.mark.parametrize(
    "args,expected",
    [
        (["{missing}"], "does not exist"),
        (["{empty}"], "has no checkpoint.pt"),
        (["{run}", "--seconds", "0"], "--seconds=0.0 is invalid; allowed: 0 < seconds ≤ 3600"),
        (["{run}", "--member", "-1"], "--member=-1 is invalid; allowed: 0 (num_seeds=1)"),
        (["{run}", "--seconds", "ten"], "argument --seconds: invalid float value: 'ten'"),
        (
            ["{run}", "--push", "hip=1"],
            "--push='hip=1' names no velocity dof; allowed: pendulum_joint",
        ),
        (["{run}", "--push", "pendulum_joint=x"], "has no finite size; allowed: DOF=<N·m·s>"),
        (
            ["{run}", "--push", "pendulum_joint=1", "--push-at", "20"],
            "--push-at=20.0 is invalid; allowed: 0 ≤ push-at < --seconds (10)",
        ),
        (
            ["{run}", "--after-failure", "-1"],
            "--after-failure=-1.0 is invalid; allowed: 0 ≤ after-failure ≤ --seconds",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(args, expected, run_dir, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    paths = {"missing": tmp_path / "nope", "empty": tmp_path / "empty", "run": run_dir}
    out = tmp_path / "out"
    assert animate.main([a.format(**paths) for a in args] + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pinrl-animate: error: ") and err.count("\n") == 1, err
    assert expected in err
    assert not out.exists()


def test_learner_without_a_deterministic_policy_is_refused(run_dir, tmp_path, capsys, monkeypatch):
    from framework.learner import Learner
    from learners.rbf_actor_critic import RBFActorCritic

    monkeypatch.setattr(RBFActorCritic, "policy", Learner.policy)  # the base class's: none
    assert animate.main([str(run_dir), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "learner 'rbf_actor_critic' has no deterministic policy(obs)" in err
    assert not (tmp_path / "out").exists()


def test_failed_animation_leaves_no_partial_file(run_dir, tmp_path, monkeypatch):
    def broken(*args):
        raise RuntimeError("no display")

    monkeypatch.setattr(animate, "gif_animation", broken)
    with pytest.raises(RuntimeError, match="no display"):
        animate.main([str(run_dir), "--seconds", "0.5", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_meshes_resolve_through_the_urdf_package_dirs(tmp_path):
    pkg = tmp_path / "my_robot" / "meshes"
    pkg.mkdir(parents=True)
    (pkg / "tet.stl").write_text(
        "solid t\n" + "".join(
            f"facet normal 0 0 1\nouter loop\n{v}endloop\nendfacet\n"
            for v in ["vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n",
                      "vertex 0 0 0\nvertex 0 1 0\nvertex 0 0 1\n",
                      "vertex 0 0 0\nvertex 0 0 1\nvertex 1 0 0\n",
                      "vertex 1 0 0\nvertex 0 1 0\nvertex 0 0 1\n"]
        ) + "endsolid t\n"
    )  # fmt: skip
    urdf = tmp_path / "my_robot" / "robot.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
        '<child link="b"/><axis xyz="0 1 0"/><limit effort="1" velocity="1" lower="-1" '
        'upper="1"/></joint><link name="b"><inertial><mass value="1"/><inertia ixx="1" '
        'ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial><visual><geometry><mesh '
        'filename="package://my_robot/meshes/tet.stl"/></geometry></visual></link></robot>'
    )

    robot = SimpleNamespace(  # the Robot hooks' defaults: no own geometry, no package dirs
        model=pin.buildModelFromUrdf(str(urdf)), cfg=SimpleNamespace(name="r", urdf=str(urdf)),
        geometry_models=lambda: None, package_dirs=None,
    )  # fmt: skip
    geom = animate.robot_geometry(robot)  # reads robot.model and robot.cfg.urdf
    (obj,) = geom.visual.geometryObjects
    assert Path(obj.meshPath) == pkg / "tet.stl"
    before = child_pids()
    html = animate.html_animation(geom, np.zeros((3, 1)), fps=30)
    assert child_pids() - before == set()
    (mesh,) = [c for c in scene_commands(html) if c["type"] == "set_object" and "b_0" in c["path"]]
    assert mesh["object"]["geometries"][0]["type"] == "_meshfile"
    assert mesh["object"]["geometries"][0]["format"] == "stl"

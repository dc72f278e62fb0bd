"""leg_stand: the Talos leg on a free foot against leg_balance's welded one; tipping; the env."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import robots.leg_stand  # noqa: F401  (registers leg_stand until robots/__init__ imports it)
from framework.contact import ContactDynamics
from framework.dynamics import Dynamics
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.robot import ROBOTS, make_robot
from framework.trainer import train
from tests.conftest import train_config

NB = 3  # the planar base's dofs, first in q and v


def robot(**fields):
    return make_robot(ROBOTS.get("leg_stand").config_class(**fields))


@pytest.fixture(scope="module")
def stand():
    return robot()


def stand_state(q_leg, v_leg, u):
    """Foot flat at rest (base 0) with the leg's (q, v) and τ = Sᵀu, batched tensors / array."""
    b = len(q_leg)
    zero = np.zeros((b, NB))
    q, v = np.concatenate((zero, q_leg), 1), np.concatenate((zero, v_leg), 1)
    return torch.from_numpy(q), torch.from_numpy(v), np.concatenate((zero, u), 1)


def leaning(stand, com_x: float) -> np.ndarray:
    """The upright leg with the ankle turned so that the whole robot's CoM is at com_x (m)."""
    welded, q = stand.welded, stand.welded.q_up.copy()
    back, front = q[0] + 0.5, q[0] - 0.5  # a smaller ankle angle leans the robot forward
    for _ in range(60):  # bisection on the CoM's x
        q[0] = (back + front) / 2
        x = welded._kinematics(q[None])[0][0, 0]
        back, front = (q[0], front) if x < com_x else (back, q[0])
    return q


def test_a_sticking_flat_foot_moves_the_leg_as_the_welded_one(stand):
    """With the foot flat at rest and sticking, the contact step's leg update is exactly the
    welded model's: the leg rows of M(v' − v) = h(τ − Cv − g) + Jᵀλ have no Jᵀλ (the contacts
    are on the foot), and v'_base = 0 leaves (v'_leg − v_leg)/h = M_ll⁻¹(τ_l − C_l v − g_l) =
    ABA of leg_balance, for any h, up to the solver's residual v'_base (tolerance 1e-12)."""
    welded, data = stand.welded.model, stand.welded.model.createData()
    _, _, u_up = stand.equilibrium()
    rng = np.random.default_rng(0)
    b, h = 8, 0.01
    q_leg = stand.welded.q_up + rng.uniform(-0.02, 0.02, (b, 3))
    v_leg = rng.uniform(-0.2, 0.2, (b, 3))
    u = u_up + rng.uniform(-5.0, 5.0, (b, 3))
    q, v, tau = stand_state(q_leg, v_leg, u)
    dyn = ContactDynamics(stand.model, stand.cfg.contact_frames, b, 0.8, tolerance=1e-12,
                          max_iterations=2000)  # fmt: skip
    q1, v1 = dyn.step(q, v, tau, h, "euler", 1)
    normal = dyn.last_forces[..., 2]
    assert (normal[:, :2].sum(-1) > 50).all() and (normal[:, 2:].sum(-1) > 50).all()  # heel, toe
    np.testing.assert_allclose(v1[:, :NB].numpy(), 0.0, atol=1e-11)
    acc = (v1[:, NB:].numpy() - v_leg) / h
    aba = np.stack([pin.aba(welded, data, q_leg[i], v_leg[i], u[i]) for i in range(b)])
    np.testing.assert_allclose(acc, aba, rtol=0, atol=1e-8)
    assert np.abs(aba).max() > 1.0  # the leg does accelerate: the comparison is not of zeros
    # and over 0.2 s (20 steps of 10 ms) the leg follows leg_balance's semi-implicit Euler
    qw, vw = torch.from_numpy(q_leg), torch.from_numpy(v_leg)
    qs, vs = q, v
    euler = Dynamics(welded, b)
    for _ in range(20):
        qs, vs = dyn.step(qs, vs, tau, h, "euler", 1)
        qw, vw = euler.step(qw, vw, u, h, "euler", 1)
    np.testing.assert_allclose(qs[:, :NB].numpy(), 0.0, atol=1e-12)
    np.testing.assert_allclose(qs[:, NB:].numpy(), qw.numpy(), rtol=0, atol=1e-10)
    np.testing.assert_allclose(vs[:, NB:].numpy(), vw.numpy(), rtol=0, atol=1e-8)


def test_upright_with_the_equilibrium_torques_stays_put_for_1_s():
    """Upright is an equilibrium of the contact model: it holds to 1e-6 over 1 s, open loop,
    at the solver tolerance 1e-10 (the unstable leg grows a solve's residual ~30× a second, so
    the default 1e-8 drifts ~1e-6)."""
    stand = robot(contact_tolerance=1e-10)
    q_up, v_up, u_up = stand.equilibrium()
    q, v, tau = stand_state(q_up[None, NB:], v_up[None, NB:], u_up[None])
    dyn = stand.make_dynamics(1)
    for _ in range(100):  # 1 s in 10 ms periods, 2 contact steps of 5 ms each
        q, v = dyn.step(q, v, tau, 0.01, "rk4", 1)
    assert np.abs(q.numpy() - q_up).max() < 1e-6 and np.abs(v.numpy()).max() < 1e-6
    total = dyn.last_forces[0, :, 2].sum()
    weight = -stand.model.gravity.linear[2] * sum(y.mass for y in stand.model.inertias)
    assert total == pytest.approx(weight, rel=1e-9)  # the ground carries the whole robot
    assert dyn.in_contact[0].any() and not stand.failure(q, v)[0]


@pytest.mark.parametrize("com_x,tips", [(0.13, True), (0.05, False)])
def test_the_foot_tips_about_its_toe_when_the_com_leaves_the_sole(com_x, tips):
    """The leg held rigid (τ = the welded foot's RNEA) with the CoM beyond the toe (0.1 m) tips
    the foot: the pitch grows, the heel lifts and unloads, the toe stays down, failure() fires
    on the tip bound; with the CoM over the sole the same holding stands."""
    stand = robot(com_bound=0.5)  # the CoM rule would fire first: test the contact's own rule
    q_leg = leaning(stand, com_x)
    zero = np.zeros(3)
    u = pin.rnea(stand.welded.model, stand.welded.model.createData(), q_leg, zero, zero)
    q, v, tau = stand_state(q_leg[None], zero[None], u[None])
    sensors = dict(zip(stand.sensor_names(), stand.sensors(q, v, torch.from_numpy(tau))[0]))
    assert sensors["com_x"] == pytest.approx(com_x, abs=1e-9)
    assert (sensors["heel_fz"] == 0) == tips and sensors["toe_fz"] > 0
    assert not stand.failure(q, v)[0]
    dyn = stand.make_dynamics(1)
    pitch, heel, toe, failed = [], [], [], None
    for k in range(100):
        q, v = dyn.step(q, v, tau, 0.01, "euler", 1)
        zs = stand._state_kinematics(q)[2][..., 2]
        pitch.append(q[0, 2].item())
        heel.append(zs[0, :2].min())
        toe.append(np.abs(zs[0, 2:]).max())
        if stand.failure(q, v)[0]:
            failed = k
            break
    if not tips:
        assert failed is None and np.abs(pitch).max() < 1e-6 and max(heel) < 1e-6
        return
    assert failed is not None and pitch[-1] >= stand.cfg.tip_bound  # failed by the tip rule
    assert np.all(np.diff(pitch) > 0) and np.all(np.diff(heel) > 0)  # tipping forward
    assert max(toe) < 1e-4  # pivoting on the toe: it stays on the ground
    assert dyn.last_forces[0, :2, 2].sum() == 0 and dyn.last_forces[0, 2:, 2].sum() > 0


@pytest.mark.parametrize(
    "fields,message",
    [
        (dict(friction=0.0), "robot.friction=0.0 is invalid; allowed: a finite friction"),
        (dict(friction=-0.5), "robot.friction=-0.5 is invalid"),
        (dict(contact_frames=["toe_middle"]), "robot.contact_frames='toe_middle' is invalid; "
                                              "allowed: frames of the model: ['universe', "),
        (dict(contact_frames=["universe"]), "robot.contact_frames='universe' is invalid; "
                                            "allowed: frames on the foot"),
        (dict(sole_width=0.0), "robot.sole_width=0.0 is invalid; allowed: a finite number > 0"),
        (dict(support=[0.1, 0.1]), "robot.support=[0.1, 0.1] is invalid; allowed: [heel, toe]"),
        (dict(contact_solver="lcp"), "robot.contact_solver='lcp' is invalid; allowed: batched, "
                                     "pinocchio"),
        (dict(contact_tolerance=0.0), "robot.contact_tolerance=0.0 is invalid; allowed: a finite"),
        (dict(contact_iterations=0), "robot.contact_iterations=0 is invalid; allowed: an integer"),
    ],
)  # fmt: skip
def test_bad_contact_fields_are_one_line_errors(fields, message):
    with pytest.raises(ConfigError) as err:
        robot(**fields)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize("override", ["robot.contact_dt=0.003", "robot.contact_dt=0.02"])
def test_a_contact_step_that_does_not_divide_the_period_is_refused(tmp_path, override,
                                                                    reliability):  # fmt: skip
    from tests.framework.test_cli import assert_refused

    assert_refused(tmp_path, ["robot=leg_stand", "learner=lqr", override],
                   f"{override} is invalid; allowed: a step that divides the control period "
                   "0.01 s", reliability)  # fmt: skip


def test_env_specs_and_a_2_s_ppo_run():
    check_env_specs(PinocchioEnv(robot(), batch_size=2))
    cfg = train_config("robot=leg_stand", "learner=ppo", "sim_time=2", "num_envs=2",
                       "learner.rollout_steps=16", "learner.minibatch_size=16",
                       "learner.epochs=1")  # fmt: skip
    r = train(cfg)
    assert r.cfg.robot.name == "leg_stand" and r.log.shape[0] == 200
    assert torch.isfinite(r.log).all() and (r.diverged == 0).all()
    assert r.env.sensor_names == ["com_x", "com_z", "heel_fz", "toe_fz", "cop_x", "foot_pitch"]


def test_the_contact_jacobian_is_pinocchios(stand):
    """ContactDynamics.terms' J (J_lin − [r]× J_ang) against pin.getConstraintsJacobian."""
    dyn, model, data = stand.make_dynamics(1), stand.model, stand.model.createData()
    rng = np.random.default_rng(1)
    q, v = rng.normal(size=(4, model.nq)), rng.normal(size=(4, model.nv))
    _, _, jac, heights = dyn.terms(q, v)
    for i in range(4):
        pin.forwardKinematics(model, data, q[i], v[i])
        pin.computeJointJacobians(model, data, q[i])
        datas = pin.StdVec_ConstraintData()
        for c in dyn.constraints:
            datas.append(c.createData())
            c.calc(model, data, datas[-1])
        expected = pin.getConstraintsJacobian(model, data, dyn.constraints, datas)
        np.testing.assert_allclose(jac[i], expected, rtol=0, atol=1e-12)
        gaps = [d.extract().constraint_position_error[2] for d in datas]
        np.testing.assert_allclose(heights[i], gaps, rtol=0, atol=1e-12)


@pytest.mark.parametrize("solver", ["admm", "pgs"])
def test_both_solvers_hold_a_free_box_at_rest_and_let_a_pushed_one_slide(solver):
    """A 1 kg free-flyer box on its 4 corners (μ = 0.5): at rest Σf_n = mg and v' = 0; pushed
    by 2μmg it slides with v_x = h(F − μmg)/m after one step."""
    model = pin.Model()
    box = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "box")
    model.appendBodyToJoint(box, pin.Inertia.FromBox(1.0, 0.2, 0.1, 0.05), pin.SE3.Identity())
    for sx in (1, -1):
        for sy in (1, -1):
            corner = pin.SE3(np.eye(3), np.array([0.1 * sx, 0.05 * sy, -0.025]))
            model.addFrame(pin.Frame(f"c{sx}{sy}", box, corner, pin.FrameType.OP_FRAME))
    frames = [f.name for f in model.frames][1:]
    dyn = ContactDynamics(model, frames, 1, 0.5, solver=solver, max_iterations=1000)
    q = torch.from_numpy(pin.neutral(model))[None]
    q[0, 2] = 0.025
    v, h, mg = torch.zeros(1, 6, dtype=torch.float64), 1e-3, 9.81
    for push, vx in ((0.0, 0.0), (2 * 0.5 * mg, h * 0.5 * mg)):
        tau = np.array([[push, 0, 0, 0, 0, 0]])
        _, v1 = dyn.step(q, v, tau, h)
        assert dyn.last_forces[0, :, 2].sum() == pytest.approx(mg, rel=1e-6)
        np.testing.assert_allclose(v1[0].numpy(), [vx, 0, 0, 0, 0, 0], atol=1e-7)


def test_the_welded_leg_lqr_acts_through_the_contact_and_tips_the_foot_past_its_reach():
    """learner=lqr on leg_stand is leg_balance's gain on the leg's entries (its linear
    surrogate): it holds small leans on the real contact, and from a lean it cannot hold on a
    foot of this size it tips or unloads the foot, which the welded model cannot show."""
    from framework.control.rollout import closed_loop
    from framework.trainer import build
    from tests.conftest import train_config

    env, lqr = build(train_config("robot=leg_stand", "learner=lqr", "sim_time=1",
                                  "num_seeds=3", "log.figures=false"))  # fmt: skip
    welded_env, welded = build(train_config("robot=leg_balance", "learner=lqr", "sim_time=1",
                                            "log.figures=false"))  # fmt: skip
    nb = 3
    gain = lqr.gain.numpy()
    assert np.abs(gain[:, :nb]).max() == 0 and np.abs(gain[:, 6 : 6 + nb]).max() == 0
    np.testing.assert_allclose(gain[:, nb:6], welded.gain.numpy()[:, :3], rtol=1e-12)
    np.testing.assert_allclose(gain[:, 6 + nb :], welded.gain.numpy()[:, 3:], rtol=1e-12)
    q0 = torch.from_numpy(env.robot.q_up).repeat(3, 1)
    q0[:, nb] += torch.tensor([0.03, -0.03, -0.1], dtype=torch.float64)  # ankle lean
    rollout = closed_loop(env, lqr.policy, q0, torch.zeros(3, 6, dtype=torch.float64), 200)
    first = rollout.first_failure.tolist()
    assert first[0] < 0 and first[1] < 0  # small leans: held for 2 s on the contact
    assert 0 <= first[2] < 20  # the CoM 8 cm forward: the foot tips or lifts within 0.2 s


def test_pinrl_animate_shows_the_foot_tip_past_the_failure(tmp_path, capsys):
    """``pinrl-animate --push foot_pitch=5 --after-failure 0.4``: the shove tips the foot past
    tip_bound, and the animation goes on past the failure, the foot pivoting on its toe edge
    (two corners on the ground, two well above it) far beyond the failure's angle."""
    from framework.outputs import write_run
    from framework.tools import animate
    from framework.tools.loaded_run import closed_loop, load_run, member_policy

    run_dir, out = tmp_path / "run", tmp_path / "anim"
    result = train(train_config("robot=leg_stand", "learner=lqr", "sim_time=0.2",
                                "log.figures=false"))  # fmt: skip
    write_run(result, run_dir, {"robot": "leg_stand", "learner": "lqr"})
    args = ["--seconds", "2", "--push", "foot_pitch=5", "--after-failure", "0.4"]
    assert animate.main([str(run_dir), *args, "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "1 failure(s) at t = 1.01 s, then 0.40 s past it" in said, said
    assert (out / "animation.gif").stat().st_size > 0 and (out / "animation.html").exists()
    run = load_run(run_dir)
    p = torch.zeros(6, dtype=torch.float64)
    p[2] = 5.0
    shown = closed_loop(run, member_policy(run, 0), 2.0, push=(1.0, p), after_failure=0.4)
    assert len(shown.q) == 101 + 40 + 1  # ended 0.4 s after the failure at step 100
    pitch = shown.q[:, 2].abs()
    assert pitch[:100].max() < 1e-3 and pitch[101] >= run.robot.cfg.tip_bound
    heights = run.robot.make_dynamics(1).terms(shown.q[1:].numpy(), shown.v[1:].numpy())[3]
    tipped = int(pitch.argmax())
    assert pitch[tipped] > 4 * run.robot.cfg.tip_bound
    low, high = np.sort(heights[tipped - 1])[:2], np.sort(heights[tipped - 1])[2:]
    assert np.abs(low).max() < 2e-3 and high.min() > 0.03  # on its edge, the other edge up

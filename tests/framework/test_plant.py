"""Per-robot plants (framework/plant.py): a batch of different plants steps as each alone, the
latency is exactly k periods, no randomisation is the nominal run bit for bit, resume is exact."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from framework.dynamics import aba_key
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.plant import PlantConfig, PlantTable
from framework.plant_dynamics import GROUP_PARALLEL, Plants, check_plant, training_plants
from framework.robot import make_robot
from framework.seeding import member_generator
from framework.trainer import train
from tests.conftest import train_config

F64 = torch.float64
RANDOM = ("robot.randomize.mass=[0.7,1.3]", "robot.randomize.com=[0.9,1.1]",
          "robot.randomize.damping=[0,0.1]", "robot.randomize.friction=[0,0.05]",
          "robot.randomize.gain=[0.8,1.2]", "robot.randomize.latency=0.01",
          "robot.randomize.noise=0.01")  # fmt: skip


def acrobot():
    return make_robot(train_config("robot=acrobot").robot)


def table_of(robot, cfg: PlantConfig, n: int, seed: int = 0) -> PlantTable:
    bodies = check_plant(cfg, "robot.randomize", robot, 0.01)
    gens = [member_generator(seed + i, 99) for i in range(n)]
    return PlantTable(cfg, robot.model, bodies, robot.actuated_dofs, gens)


def env_on(robot, table: PlantTable, plant_of_row, latency: int = 0) -> PinocchioEnv:
    u0 = np.zeros(robot.nu)
    plants = Plants(table, np.asarray(plant_of_row), latency, u0, [], 4, redraw=False)
    return PinocchioEnv(robot, len(plant_of_row), 0.01, "rk4", plants=plants)


def roll(env: PinocchioEnv, q, v, torques: torch.Tensor):
    out = []
    for u in torques:
        q, v, _, _ = env.transition(q, v, u, reward=False)
        out.append(torch.cat((q, v), -1))
    return torch.stack(out)


def start(robot, b: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    q = 0.05 * torch.randn(b, robot.model.nq, generator=g, dtype=F64)
    v = 0.2 * torch.randn(b, robot.model.nv, generator=g, dtype=F64)
    return q, v


@pytest.mark.parametrize("rows", [1, GROUP_PARALLEL + 4])
def test_a_batch_of_different_plants_steps_as_each_plant_alone(rows):
    """Three plants (masses, levers, inertias, friction, gains) in one batch, `rows` robots each
    (one pin.aba each, or one pin.abaInParallel call per plant): each robot's trajectory is
    the one it has alone on its plant."""
    robot = acrobot()
    cfg = PlantConfig(mass=[0.5, 1.5], com=[0.8, 1.2], inertia=[0.7, 1.3], damping=[0, 0.2],
                      friction=[0, 0.1], gain=[0.7, 1.3])  # fmt: skip
    table = table_of(robot, cfg, 3)
    assert not np.allclose(table.scale["mass"][0], table.scale["mass"][1])
    of_row = np.repeat(np.arange(3), rows)
    q, v = start(robot, len(of_row))
    u = 2.0 * torch.randn(30, len(of_row), robot.nu, generator=torch.Generator().manual_seed(1),
                          dtype=F64)  # fmt: skip
    batch = roll(env_on(robot, table, of_row), q, v, u)
    for r in [0, rows, 3 * rows - 1]:
        p, alone_table = of_row[r], table_of(robot, cfg, 1, seed=50)  # then given plant p's
        for name, x in table.scale.items():
            alone_table.scale[name][0] = x[p]
        alone_table.damping[0], alone_table.friction[0] = table.damping[p], table.friction[p]
        alone_table.gain[0] = table.gain[p]
        alone = roll(env_on(robot, alone_table, [0]), q[r : r + 1], v[r : r + 1], u[:, r : r + 1])
        assert torch.allclose(batch[:, r], alone[:, 0], rtol=0, atol=1e-12), r
    nominal = roll(PinocchioEnv(robot, len(of_row), 0.01, "rk4"), q, v, u)
    assert not torch.allclose(batch, nominal, atol=1e-3)  # the plants are not the model


def test_a_plant_model_scales_the_links_inertias_as_documented():
    robot = acrobot()
    table = table_of(robot, PlantConfig(mass=[2.0, 2.0], com=[0.5, 0.5], inertia=[3.0, 3.0]), 1)
    model, nominal = table.plant_model(0), robot.model
    for j in table.bodies:
        a, b = model.inertias[j], nominal.inertias[j]
        assert a.mass == pytest.approx(2 * b.mass)
        assert np.allclose(a.lever, 0.5 * b.lever)
        assert np.allclose(a.inertia, 6 * b.inertia)


def test_the_latency_delays_the_command_by_exactly_k_periods():
    """With latency k·dt the robot gets u_{t−k} (u* before): the nominal env driven by the
    shifted commands gives the same states, bit for bit."""
    robot = acrobot()
    k, steps = 3, 25
    table = table_of(robot, PlantConfig(latency=0.03), 2)
    q, v = start(robot, 2)
    u = torch.randn(steps, 2, robot.nu, generator=torch.Generator().manual_seed(2), dtype=F64)
    delayed = roll(env_on(robot, table, [0, 1], latency=k), q, v, u)
    shifted = torch.cat((torch.zeros(k, 2, robot.nu, dtype=F64), u[:-k]))
    assert torch.equal(delayed, roll(PinocchioEnv(robot, 2, 0.01, "rk4"), q, v, shifted))
    assert not torch.equal(delayed, roll(PinocchioEnv(robot, 2, 0.01, "rk4"), q, v, u))


PPO = ("experiment=pendulum_ppo", "num_envs=2", "learner.rollout_steps=16",
       "learner.minibatch_size=16", "learner.epochs=1", "sim_time=0.6", "num_seeds=2")  # fmt: skip
NEUTRAL = ("robot.randomize.mass=[1,1]", "robot.randomize.com=[1,1]",
           "robot.randomize.inertia=[1,1]", "robot.randomize.damping=[0,0]",
           "robot.randomize.friction=[0,0]", "robot.randomize.gain=[1,1]")  # fmt: skip


def test_plants_that_equal_the_model_give_todays_run_bit_for_bit():
    """Every randomised parameter at its nominal value (the per-robot plant path: own models,
    friction term, gains): the same log and weights as the run without randomisation."""
    plain = train(train_config(*PPO))
    neutral = train(train_config(*PPO, *NEUTRAL))
    assert neutral.env.plants is not None and neutral.env._rows  # it took the plant path
    assert torch.equal(plain.log, neutral.log)
    for a, b in zip(plain.learner.params, neutral.learner.params):
        assert torch.equal(a, b)


def test_a_randomised_run_resumes_bit_for_bit():
    cfg = train_config(*PPO, *RANDOM, "starts.mode=uniform", "checkpoint_every=25")
    saved = []
    full = train(cfg, on_checkpoint=lambda c: saved.append(copy.deepcopy(c)))
    resumed = train(cfg, resume=saved[0])
    assert saved[0]["plants"] is not None
    assert torch.equal(full.log[25:], resumed.log[25:])
    for a, b in zip(full.learner.params, resumed.learner.params):
        assert torch.equal(a, b)
    assert np.array_equal(full.env.plants.table.gain, resumed.env.plants.table.gain)


def test_training_robots_pick_shared_plants_at_each_start_from_their_own_streams():
    """The plants are one sample from robot.randomize.seed; row r picks among them at each of
    its starts from its member's stream: member 6's picks are the same alone as beside 5."""
    cfg = train_config("robot=pendulum", *RANDOM).robot.randomize
    robot = make_robot(train_config("robot=pendulum", *RANDOM).robot)
    two = training_plants(cfg, robot, [5, 6], 2, 0.01)
    one = training_plants(cfg, robot, [6], 2, 0.01)
    assert len(two.table) == cfg.plants and np.array_equal(two.table.gain, one.table.gain)
    picks = [two.of().copy()]
    for _ in range(20):
        two.restart(np.array([False, False, True, False]))
        one.restart(np.array([True, False]))
        assert np.array_equal(two.of()[2:], one.of())
        picks.append(two.of().copy())
    picks = np.stack(picks)
    assert (picks[:, [0, 1, 3]] == picks[0, [0, 1, 3]]).all()  # only row 2 started again
    assert len(set(picks[:, 2].tolist())) > 5  # and it picked among the 16 plants


def test_with_plants_null_each_start_draws_the_robots_own_plant():
    cfg = train_config("robot=pendulum", *RANDOM, "robot.randomize.plants=null").robot.randomize
    robot = make_robot(train_config("robot=pendulum").robot)
    two = training_plants(cfg, robot, [5, 6], 2, 0.01)
    one = training_plants(cfg, robot, [6], 2, 0.01)
    assert np.array_equal(two.table.gain[2:], one.table.gain)  # member 6's, in either batch
    before = two.table.gain.copy()
    two.restart(np.array([False, True, False, False]))
    assert np.array_equal(two.table.gain[[0, 2, 3]], before[[0, 2, 3]])
    assert not np.array_equal(two.table.gain[1], before[1])


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("mass", "[0,1.3]", "0 < low ≤ high"),
        ("mass", "[1.3,0.7]", "0 < low ≤ high"),
        ("inertia", "[-1,1]", "0 < low ≤ high"),
        ("damping", "[-0.1,0]", "0 ≤ low ≤ high"),
        ("latency", "-0.01", "whole number of periods"),
        ("latency", "0.015", "whole number of periods"),
        ("noise", "-1", "σ ≥ 0"),
        ("plants", "0", "an integer ≥ 1, or null"),
        ("links", "[nolink]", "bodies of the model"),
    ],
)
def test_bad_plant_ranges_are_one_line_naming_the_field(field, value, needle):
    cfg = train_config("robot=pendulum", f"robot.randomize.{field}={value}")
    if field != "links":
        with pytest.raises(ConfigError, match=needle) as err:
            train(cfg)
    else:
        cfg = train_config("robot=pendulum", "robot.randomize.mass=[0.9,1.1]",
                           f"robot.randomize.{field}={value}")  # fmt: skip
        with pytest.raises(ConfigError, match=needle) as err:
            train(cfg)
    assert f"robot.randomize.{field}" in str(err.value) and "\n" not in str(err.value)


def test_a_contact_robot_refuses_per_robot_inertias_in_one_line():
    cfg = train_config("experiment=leg_stand", "robot.randomize.mass=[0.7,1.3]")
    with pytest.raises(ConfigError, match="steps its own dynamics") as err:
        train(cfg)
    assert "robot.randomize.mass" in str(err.value) and "\n" not in str(err.value)


def test_leg_balance_reads_its_sensors_on_each_robots_own_plant():
    """The ZMP and ground force come from each robot's plant (its masses in the ground's
    wrench and the ABA), as the leg on that plant alone reads them; at factor 1, the model's."""
    robot = make_robot(train_config("experiment=leg_balance").robot)
    table = table_of(robot, PlantConfig(mass=[0.6, 1.4]), 2)
    q = torch.from_numpy(robot.q_up).expand(4, -1).clone() + 0.01
    v = torch.full((4, robot.model.nv), 0.05, dtype=F64)
    u = torch.from_numpy(robot.equilibrium()[2]).expand(4, -1).clone()
    env = env_on(robot, table, [0, 0, 1, 1])
    env.transition(q, v, u, reward=False)
    for r, p in enumerate([0, 0, 1, 1]):
        alone = robot.for_plant(table.plant_model(p)).sensors(
            q[r : r + 1], v[r : r + 1], u[r : r + 1]
        )
        # alone pin.aba (Pinocchio's LOCAL ABA), in the batch abaInParallel (WORLD): to rounding
        assert torch.allclose(env.last_sensors[r], alone[0], rtol=1e-10, atol=1e-12)
    assert not torch.allclose(env.last_sensors[0], env.last_sensors[2], atol=1e-6)
    unit = table_of(robot, PlantConfig(mass=[1.0, 1.0]), 1)
    same = env_on(robot, unit, [0, 0, 0, 0])
    same.transition(q, v, u, reward=False)
    assert torch.allclose(same.last_sensors, robot.sensors(q, v, u), rtol=1e-10, atol=1e-12)


def test_the_plant_stepper_reuses_the_sensors_aba_bit_for_bit():
    """leg_balance on two plants, GROUP_PARALLEL + 4 robots each: the sensors' ABA of every
    row on its plant is handed to the stepper, whose first RK4 stage takes it; the step equals
    the stepper's own, which computes every stage, bit for bit."""
    robot = make_robot(train_config("experiment=leg_balance").robot)
    table = table_of(robot, PlantConfig(mass=[0.6, 1.4]), 2)
    n = GROUP_PARALLEL + 4
    env = env_on(robot, table, [0, 1] * n)  # the plants interleaved: grouped, then scattered
    q = torch.from_numpy(robot.q_up).expand(2 * n, -1).clone() + 0.01
    v = torch.full((2 * n, robot.model.nv), 0.05, dtype=F64)
    u = torch.from_numpy(robot.equilibrium()[2]).expand(2 * n, -1).clone()
    tau = env.joint_torques(u.numpy())
    own = env.dynamics.step(q, v, tau, env.dt, "rk4", 1)  # no sensors read: every stage its own
    env.read_sensors(q, v, torch.from_numpy(tau))
    plants = env.plants.of()
    assert env.dynamics._sensed[0] == aba_key(q.numpy(), v.numpy(), tau, plants)
    q_next, v_next, _, _ = env.transition(q, v, u, reward=False)
    assert env.dynamics._sensed is None  # taken by the first stage
    assert torch.equal(q_next, own[0]) and torch.equal(v_next, own[1])


@pytest.mark.skipif(not make_robot(train_config("experiment=leg_balance").robot)
                    .ground_wrench.compiled, reason="built with a C compiler")  # fmt: skip
def test_leg_sensors_on_plants_in_one_call_equal_each_plants_own_c_call_bit_for_bit():
    """The CoM and the ground's wrench of rows on 3 plants (mass, CoM and inertia factors), each
    row's links in one C call, equal the C call of the leg on each plant alone
    (:meth:`Robot.for_plant`), bit for bit; and the batch's sensors equal the plants' own."""
    robot = make_robot(train_config("experiment=leg_balance").robot)
    cfg = PlantConfig(mass=[0.6, 1.4], com=[0.8, 1.2], inertia=[0.7, 1.3])
    table = table_of(robot, cfg, 3)
    rows = 9
    of_row = np.array([2, 0, 1, 1, 0, 2, 2, 1, 0])
    q, v = start(robot, rows, seed=3)
    q = q + torch.from_numpy(robot.q_up)
    a = np.random.default_rng(0).normal(size=(rows, robot.model.nv))
    inertias = table.row_inertias(of_row)
    levers, mass = robot.kinematics.row_levers(inertias.mass, inertias.lever)
    com = robot.kinematics.chain(q.numpy(), None, levers, mass)[0]
    bodies = robot.ground_wrench.row_bodies(inertias.mass, inertias.lever, inertias.inertia)
    wrench = robot.ground_wrench(q.numpy(), v.numpy(), a, bodies=bodies)
    for p in range(3):
        on = robot.for_plant(table.plant_model(p))
        mine = of_row == p
        assert np.array_equal(com[mine], on.kinematics.chain(q.numpy()[mine])[0])
        assert np.array_equal(wrench[mine], on.ground_wrench(q.numpy()[mine], v.numpy()[mine],
                                                             a[mine]))  # fmt: skip
    assert not np.allclose(wrench[of_row == 0][0], wrench[of_row == 1][0])
    env = env_on(robot, table, of_row)
    u = torch.from_numpy(robot.equilibrium()[2]).expand(rows, -1).clone()
    batched = env.read_sensors(q, v, u)
    by_plant = torch.empty_like(batched)
    for p in range(3):
        mine = torch.from_numpy(of_row == p)
        by_plant[mine] = robot.for_plant(table.plant_model(p)).sensors(q[mine], v[mine], u[mine])
    # the plant's own robot reads its ABA with pin.aba (Pinocchio's LOCAL convention) below
    # its batched size, the plant stepper per row too: to rounding
    assert torch.allclose(batched, by_plant, rtol=1e-10, atol=1e-12)


def test_leg_sensors_on_plants_take_the_plants_friction_and_fall_back_without_the_c(monkeypatch):
    """The sensors' ABA on a plant with joint damping is that of τ + τ_f(v); where the C is not
    built, the env reads them plant by plant (Robot.for_plant), the same to rounding."""
    from framework.plant import friction_torque
    from robots import leg_kinematics

    robot = make_robot(train_config("experiment=leg_balance").robot)
    table = table_of(robot, PlantConfig(mass=[0.6, 1.4], damping=[5.0, 10.0]), 2)
    of_row = np.array([0, 1, 1, 0])
    q, v = start(robot, 4, seed=5)
    q = q + torch.from_numpy(robot.q_up)
    u = torch.from_numpy(robot.equilibrium()[2]).expand(4, -1).clone()
    env = env_on(robot, table, of_row)
    batched = env.read_sensors(q, v, u)
    tau_f = friction_torque(v.numpy(), table.damping[of_row], table.friction[of_row], 0.05)
    damped = torch.from_numpy(u.numpy() + tau_f)
    for r, p in enumerate(of_row):
        alone = robot.for_plant(table.plant_model(p)).sensors(q[r : r + 1], v[r : r + 1],
                                                             damped[r : r + 1])  # fmt: skip
        assert torch.allclose(batched[r], alone[0], rtol=1e-10, atol=1e-12)
    monkeypatch.setattr(leg_kinematics, "_leg_kinematics", None)
    fallback = env_on(robot, table, of_row).read_sensors(q, v, u)
    assert torch.allclose(fallback, batched, rtol=1e-10, atol=1e-12)
    assert not torch.allclose(batched, env_on(robot, table_of(robot, PlantConfig(
        mass=[0.6, 1.4]), 2), of_row).read_sensors(q, v, u), atol=1e-6)  # fmt: skip

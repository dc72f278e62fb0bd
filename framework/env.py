"""A TorchRL environment driven by Pinocchio ABA for any robot plugin, batched over B robots."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from framework.commands import Commands, observed
from framework.dynamics import INTEGRATORS
from framework.plant_dynamics import PlantDynamics, Plants, by_plant
from framework.pushes import PushConfig, Pushes
from framework.robot import Robot
from framework.starts import StartConfig, StartDistribution


class PinocchioEnv(EnvBase):
    """B independent copies of a robot; action = actuator commands u [nu] within the effort
    limits, applied as joint torques τ = Sᵀu (passive joints get none).

    Keys: ``q``, ``v``, ``observation`` (the learner's x), ``action``, ``reward``,
    ``terminated`` (= the robot's failure predicate), ``done``, ``truncated``, and ``sensors``
    when the robot has sensor outputs (CoM, ZMP, ...: :meth:`Robot.sensors`). A task with
    commands (a reach's target, framework/commands.py) draws each robot's at its starts; the
    observation ends with it.
    A failed member is re-initialised by ``reset`` with a ``_reset`` mask (TorchRL
    partial reset), or by :meth:`reinit` in the trainer's fast path.

    Args:
        robot: the robot plugin (model + task).
        batch_size: B.
        dt: control period in s; τ is held constant over it.
        integrator: ``"euler"`` (semi-implicit) or ``"rk4"``.
        substeps: integrator steps per control period.
        max_acceleration: a mean |Δv|/dt above this over one period counts as diverged.
        starts: where members start and are re-initialised; default: the robot's fixed states.
        pushes: the random pushes the trainer applies; default: none.
        plants: each robot's own plant (model errors: framework/plant.py); default: the model.
    """

    def __init__(
        self,
        robot: Robot,
        batch_size: int = 1,
        dt: float = 0.01,
        integrator: str = "rk4",
        substeps: int = 1,
        parallel_threshold: int = 64,
        max_acceleration: float = 1e4,
        starts: StartDistribution | None = None,
        pushes: Pushes | None = None,
        plants: Plants | None = None,
    ):
        if integrator not in INTEGRATORS:
            raise ValueError(f"env.integrator={integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        super().__init__(batch_size=torch.Size([batch_size]), device="cpu")
        self.robot = robot
        self.dt, self.integrator, self.substeps = float(dt), integrator, int(substeps)
        robot.check_period(self.dt / self.substeps)
        self.max_acceleration = float(max_acceleration)
        self.plants = plants
        """Each robot's plant, its pending commands and sensor noise; None: the model itself."""
        table = None if plants is None else plants.table
        if table is not None and (table.cfg.inertias or table.cfg.damping or table.cfg.friction):
            self.dynamics = PlantDynamics(robot.model, batch_size, plants, parallel_threshold)
        else:
            self.dynamics = robot.make_dynamics(batch_size, parallel_threshold)
        self._rows = isinstance(self.dynamics, PlantDynamics)
        self._plant_robots: dict[int, tuple] = {}  # plant → (its model, the robot on it)
        model = robot.model
        self.nq, self.nv, self.nu = model.nq, model.nv, robot.nu
        self._dofs = robot.actuated_dofs
        self._all_actuated = self.nu == self.nv
        self._tau_high = robot.effort_bound()
        self._tau_low = -self._tau_high
        self.tau_max = torch.as_tensor(self._tau_high.copy())
        """|u| bound [nu] of the actuators."""
        seeds = list(range(batch_size))
        self.starts = starts or StartDistribution(StartConfig(), robot, seeds)
        self.pushes = pushes or Pushes(PushConfig(), model, seeds, dt)
        s = self.starts
        self.q_init, self.v_init, self.q_reinit, self.v_reinit = (
            s.q_init,
            s.v_init,
            s.q_reinit,
            s.v_reinit,
        )  # the robot's fixed initial and re-initial states [B, nq], [B, nv]
        self.commands = (
            None if robot.command_box() is None else Commands(robot, s.seeds, s.num_envs)
        )
        """Each robot's task command (framework/commands.py); None: the task has none."""
        self.state_dim = robot.observation(s.q_init[:1], s.v_init[:1]).shape[-1]
        """The robot's own observation's size (the commands' columns follow it)."""
        self.obs_dim = observed(robot, s.q_init[:1], s.v_init[:1]).shape[-1]
        self.sensor_names = robot.sensor_names()
        self.last_sensors = torch.zeros(batch_size, len(self.sensor_names), dtype=torch.float64)
        """Sensor outputs of the last :meth:`transition` ``[B, S]`` (at its start state)."""
        self._q, self._v = self.starts.initial()
        self._make_specs(batch_size)

    def _make_specs(self, b: int) -> None:
        f64 = torch.float64
        self.observation_spec = Composite(
            observation=Unbounded(shape=(b, self.obs_dim), dtype=f64),
            q=Unbounded(shape=(b, self.nq), dtype=f64),
            v=Unbounded(shape=(b, self.nv), dtype=f64),
            diverged=Categorical(2, shape=(b, 1), dtype=torch.bool),
            shape=(b,),
        )
        if self.sensor_names:
            n = len(self.sensor_names)
            self.observation_spec["sensors"] = Unbounded(shape=(b, n), dtype=f64)
        self.action_spec = Bounded(
            low=-self.tau_max.expand(b, -1), high=self.tau_max.expand(b, -1), dtype=f64
        )
        self.reward_spec = Unbounded(shape=(b, 1), dtype=f64)
        self.done_spec = Composite(
            done=Categorical(2, shape=(b, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            truncated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            shape=(b,),
        )

    # --- the fast path, shared by _step and the trainer ------------------------------------
    def transition(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor,
                   reward: bool = True, external: np.ndarray | None = None,
                   rows: np.ndarray | None = None):  # fmt: skip
        """One control period: (q', v', reward [B], failure [B]); u [B, nu] is clipped to the
        limits and acts as τ = Sᵀu (on a perturbed plant: the command of ``latency`` periods
        before, times the plant's gain).

        ``reward=False`` (a closed loop that learns nothing) returns None for the reward.
        ``external``: a generalized force [B, nv] added to Sᵀu over the period (a push).
        ``rows``: the batch rows (q, v) are (a closed loop's live robots); None: all B.

        The robot's sensors are read at (q, v, τ) into :attr:`last_sensors`; the transition
        fails if the state reached fails or the sensors do (:meth:`Robot.sensor_failure`).
        """
        # the ufuncs np.clip calls, without its ~5 µs of argument checks per call
        u = np.minimum(np.maximum(tau.numpy(), self._tau_low), self._tau_high)
        if self.plants is not None:
            u = self.plants.act(u, rows)
        tau = self.joint_torques(u)
        robot = self.robot
        if external is not None:
            tau = tau + external
        if self.sensor_names:
            self.last_sensors = self.read_sensors(q, v, torch.from_numpy(tau), rows)
        if self._rows:
            q, v = self.dynamics.step(q, v, tau, self.dt, self.integrator, self.substeps, rows)
        else:
            q, v = self.dynamics.step(q, v, tau, self.dt, self.integrator, self.substeps)
        failed = robot.failure(q, v)
        if self.sensor_names:
            failed = failed | robot.sensor_failure(self.last_sensors)
        if not reward:
            return q, v, None, failed
        if self.commands is None:
            return q, v, robot.reward(q, v), failed
        return q, v, robot.reward(q, v, command=self.commands.of(rows)), failed

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor | None:
        """The robot's :meth:`~framework.robot.Robot.task_error` [B] of every row (under its
        command, where the task has them)."""
        if self.commands is None:
            return self.robot.task_error(q, v)
        return self.robot.task_error(q, v, command=self.commands.of())

    def read_sensors(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor,
                     rows: np.ndarray | None = None) -> torch.Tensor:  # fmt: skip
        """The robot's sensors at (q, v, τ) of ``rows``; on plants with their own inertias, from
        each row's ABA on its plant (the stepper's first stage takes it) and its links
        (:meth:`Robot.sensors_on_plants`), or, for a robot without that, plant by plant by the
        robot on each plant (:meth:`Robot.for_plant`) under τ + its friction τ_f(v)."""
        plants = self.plants
        if plants is None or not plants.table.cfg.inertias:
            return self.robot.sensors(q, v, tau)
        a = self.dynamics.sensed_acceleration(q.numpy(), v.numpy(), tau.numpy(), rows)
        of_rows = plants.of(rows)
        out = self.robot.sensors_on_plants(q, v, a, plants.table.row_inertias(of_rows))
        if out is not None:
            return out
        out = torch.empty(len(q), len(self.sensor_names), dtype=torch.float64)
        felt = torch.from_numpy(self.dynamics.with_friction(v.numpy(), tau.numpy(), of_rows))
        by_plant(of_rows, out, self._plant_sensors, q, v, felt)
        return out

    def _plant_sensors(self, p: int, out: torch.Tensor, q, v, tau) -> None:
        """``out`` = the sensors of plant p's rows, read by the robot on that plant."""
        model = self.plants.table.plant_model(p)
        held = self._plant_robots.get(p)
        if held is None or held[0] is not model:
            held = self._plant_robots[p] = (model, self.robot.for_plant(model))
        out.copy_(held[1].sensors(q, v, tau))

    def solver_misses(self) -> np.ndarray | None:
        """Each robot's contact solves that stopped short of their tolerance since the last
        call [B] (then reset); None for a robot without a contact solver."""
        take = getattr(self.dynamics, "take_unconverged", None)
        return None if take is None else take()

    def joint_torques(self, u: np.ndarray) -> np.ndarray:
        """τ = Sᵀu [B, nv] for actuator commands u [B, nu]."""
        if self._all_actuated:
            return u
        tau = np.zeros((u.shape[0], self.nv))
        tau[:, self._dofs] = u
        return tau

    def diverged(
        self, v: torch.Tensor, tau: torch.Tensor, q_next: torch.Tensor, v_next: torch.Tensor
    ) -> torch.Tensor:
        """Bool [B]: a non-finite torque or state, or a mean acceleration over the bound."""
        bad = self.divergence(v, tau, q_next, v_next)
        return torch.zeros(len(v), dtype=torch.bool) if bad is None else bad

    def divergence(
        self, v: torch.Tensor, tau: torch.Tensor, q_next: torch.Tensor, v_next: torch.Tensor
    ) -> torch.Tensor | None:
        """:meth:`diverged`, or None where no member diverged: the usual step, which one scalar
        test decides (numpy on views of the tensors: exact predicates, a fraction of torch's
        per-op cost)."""
        tau, q_next = tau.numpy(), q_next.numpy()
        jump = np.abs(v_next.numpy() - v.numpy())
        bound = self.max_acceleration * self.dt
        # NaN or inf in v' makes the largest jump NaN; in τ or q', their sum times 0 NaN (so may
        # an overflow of the sum: then the exact test below finds no row): all fail the test
        largest = np.maximum.reduce(jump, None, initial=0.0)
        if largest + 0.0 * (np.add.reduce(tau, None) + np.add.reduce(q_next, None)) <= bound:
            return None
        bad = ~(jump.max(-1) <= bound)  # also NaN or inf in v'
        bad |= ~(np.isfinite(tau).all(-1) & np.isfinite(q_next).all(-1))
        return torch.from_numpy(bad) if bad.any() else None

    def reinit(self, q: torch.Tensor, v: torch.Tensor, mask: torch.Tensor):
        """(q, v) with the members in ``mask`` [B] re-initialised (:attr:`starts` decides where;
        a randomised plant is drawn anew)."""
        if self.plants is not None:
            self.plants.restart(mask.numpy())
        if self.commands is not None:
            self.commands.restart(mask.numpy())
        return self.starts.reinit(q, v, mask)

    def observe(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """The observation [B, d] the controller sees: the robot's, plus the plant's sensor
        noise, then each robot's command where the task has them."""
        obs = self.robot.observation(q, v)
        if self.plants is not None:
            obs = self.plants.sense(obs)
        return obs if self.commands is None else torch.cat((obs, self.commands.values), -1)

    # --- EnvBase ------------------------------------------------------------------------
    def _state_td(self, q, v, done: torch.Tensor, diverged: torch.Tensor | None = None):
        done = done.reshape(*self.batch_size, 1)
        diverged = torch.zeros_like(done) if diverged is None else diverged.reshape(done.shape)
        td = TensorDict(
            {
                "q": q,
                "v": v,
                "diverged": diverged,
                "observation": self.observe(q, v),
                "done": done.clone(),
                "terminated": done.clone(),
                "truncated": torch.zeros_like(done),
            },
            batch_size=self.batch_size,
        )
        if self.sensor_names:
            td.set("sensors", self.last_sensors)
        return td

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            if self.plants is not None:
                self.plants.restart()
            if self.commands is not None:
                self.commands.restart()
            self._q, self._v = self.starts.initial()
        else:
            self._q, self._v = self.reinit(self._q, self._v, mask.reshape(-1))
        if self.sensor_names:  # at a reset no torque has acted yet: the sensors under τ = 0
            self.last_sensors = self.read_sensors(self._q, self._v, torch.zeros_like(self._v))
        return self._state_td(self._q, self._v, torch.zeros(self.batch_size, dtype=torch.bool))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One transition; a diverged member ends terminated with ``diverged`` set."""
        v0, tau = tensordict["v"], tensordict["action"]
        q, v, reward, failed = self.transition(tensordict["q"], v0, tau)
        diverged = self.diverged(v0, tau, q, v)
        self._q, self._v = q, v
        out = self._state_td(q, v, failed | diverged, diverged)
        out.set("reward", reward.unsqueeze(-1))
        return out

    def _set_seed(self, seed: int | None) -> None:
        """Member i's starts and pushes are drawn from seed + i from now on (the dynamics are
        deterministic); the next ``reset`` draws its initial states from these streams."""
        if seed is not None:
            members = range(len(self.starts.seeds))
            self.starts.reseed([seed + i for i in members])
            self.pushes.reseed([seed + i for i in members])
            if self.commands is not None:
                self.commands.reseed([seed + i for i in members])

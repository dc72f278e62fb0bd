"""``pinrl-bench``: one table of speeds from one run, each against a baseline timed in that run.

Rows: the paper run and the LQR reference (B = 1 and a large batch) as loop wall time, with the
evaluation every run adds after its loop (basin from 121 starts, and the LQR's) as a ratio; the
paper runs against a plain numpy + ``pin.aba`` loop of the same learner timed in the same run
(:mod:`framework.tools.bench_reference`), and against the LQR run; env
stepping alone at several batch sizes as µs per env-step, as a ratio to the raw Pinocchio ABA
calls of the same physics (RK4: four ABA evaluations per step), and against gymnasium's Pendulum-v1.
Machines are shared and noisy: every timing is the best of ``--repeat`` runs.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin
import torch

from framework.config import compose_train_config
from framework.control.evaluation import evaluate_run
from framework.control.linearize import equilibrium
from framework.robot import ROBOTS
from framework.tools.cli import CommandParser, UsageError, positive_int, positive_ints, run_command
from framework.trainer import build, train
from learners import rbf_fused
from robots.leg_stand import LegStandConfig


def best_time(fn: Callable[[], None], repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls of fn (after one warm-up call)."""
    return best_times([fn], repeat)[0]


def best_times(fns: list[Callable[[], None]], repeat: int) -> list[float]:
    """Each fn's smallest wall time of ``repeat`` calls (after one warm-up call each), the
    calls taken in turns: a slow spell of this shared machine slows them all, not one row."""
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for fn, spent in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            spent.append(time.perf_counter() - t0)
    return [min(x) for x in times]


def paper_run(
    batch: int,
    sim_time: float,
    robot_overrides: list[str],
    repeat: int = 1,
    beside: Callable[[], None] | None = None,
) -> dict:
    """Loop wall time of the paper's learner (imports and set-up excluded), the best of
    ``repeat`` runs (the same seeds, so the same results). ``beside``: a baseline timed after
    each run, in turns with them (its times in ``beside_s``), so that a slow spell of this
    shared machine slows both."""
    cfg = compose_train_config(
        [f"num_seeds={batch}", f"sim_time={sim_time}", "log.progress=false", "log.members=1",
         *robot_overrides]
    )  # fmt: skip
    runs, beside_s = [], []
    for _ in range(repeat):
        runs.append(train(cfg))
        if beside is not None:
            t0 = time.perf_counter()
            beside()
            beside_s.append(time.perf_counter() - t0)
    result = min(runs, key=lambda r: r.wall_time)
    t0 = time.perf_counter()
    evaluate_run(result)  # what every pinrl-train run adds after its loop (figures aside)
    eval_s = time.perf_counter() - t0
    steps = cfg.steps * batch
    return {
        "wall_s": result.wall_time,
        "eval_s": eval_s,
        "eval_ratio": eval_s / result.wall_time,
        "env_steps_per_s": steps / result.wall_time,
        "success_rate": sum(result.success()) / batch,
        "failures_median": result.failures.double().median().item(),
        "beside_s": beside_s,
    }


def env_stepping(batch: int, steps: int, repeat: int, robot_overrides: list[str]) -> dict:
    """µs per env-step of the env's transition, of EnvBase.step, and of raw ABA calls.

    The transition is stepped as a loop steps it, from the initial states under the torque of
    the robot's equilibrium plus a random ±5 % of the limits, a member that fails re-initialised
    (that timed too): every state is one a run meets. (Chained under a random torque alone the
    robot falls, spins and ends in NaN, whose arithmetic costs other than a run's: the sine of a
    large angle, 4×.) The raw calls evaluate ABA at the initial states."""
    cfg = compose_train_config([f"num_seeds={batch}", "log.progress=false", "eval.enabled=false",
                                *robot_overrides])  # fmt: skip
    env, _ = build(cfg)
    g = torch.Generator().manual_seed(0)
    q, v = env.q_init.clone(), env.v_init.clone()
    try:  # the torque holding the equilibrium (robots that have none: zero)
        u_eq = torch.as_tensor(equilibrium(env.robot).tau, dtype=torch.float64)
    except ValueError:
        u_eq = torch.zeros(env.nu, dtype=torch.float64)
    tau = u_eq + (torch.rand(batch, env.nu, generator=g, dtype=torch.float64) - 0.5) * (
        0.1 * env.tau_max
    )

    def ours():
        qq, vv = q, v
        for _ in range(steps):
            qq, vv, _, failed = env.transition(qq, vv, tau)
            if failed.numpy().any():
                qq, vv = env.reinit(qq, vv, failed)

    model = env.robot.model
    qn, vn, tn = q.numpy().copy(), v.numpy().copy(), env.joint_torques(tau.numpy())
    evals = 4 * env.substeps if env.integrator == "rk4" else env.substeps
    if env.dynamics.parallel:
        pool, threads = env.dynamics.pool, env.dynamics.num_threads
        a = np.empty((model.nv, batch), order="F")
        qt, vt, tt = np.asfortranarray(qn.T), np.asfortranarray(vn.T), np.asfortranarray(tn.T)

        def raw():
            for _ in range(steps * evals):
                pin.abaInParallel(threads, pool, qt, vt, tt, a)
    else:
        datas = [model.createData() for _ in range(batch)]

        def raw():
            for _ in range(steps * evals):
                for i, d in enumerate(datas):
                    pin.aba(model, d, qn[i], vn[i], tn[i])

    td = env.reset()
    td["action"] = tau

    def torchrl_step():
        for _ in range(steps):
            env.step(td)

    n = steps * batch
    ours_s, raw_s = best_times([ours, raw], repeat)
    row = {"pinrl_us": ours_s / n * 1e6, "raw_aba_us": raw_s / n * 1e6}
    threads_now = torch.get_num_threads()
    row["torchrl_step_us"] = best_time(torchrl_step, max(1, repeat // 2)) / n * 1e6
    torch.set_num_threads(threads_now)
    row["ratio_to_raw"] = row["pinrl_us"] / row["raw_aba_us"]
    return row


def contact_table(results: dict, batches: list[int], steps: int, repeat: int) -> list[str]:
    """The contact step's cost: leg_stand against leg_balance at each batch size (both already
    timed in ``results["env"]``), and Pinocchio's solver robot by robot at the largest."""
    env, rows = results["env"], []
    stand, balance = env["leg_stand"], env["leg_balance"]
    for b in batches:
        ratio = stand[b]["pinrl_us"] / balance[b]["pinrl_us"]
        rows.append((f"leg_stand (batched, {LegStandConfig.contact_dt * 1e3:g} ms steps)", b,
                     stand[b]["pinrl_us"], balance[b]["pinrl_us"], ratio))  # fmt: skip
    b = max(batches)
    per_robot = env_stepping(
        b,
        max(2, steps // max(1, b // 64)),
        1,
        ["robot=leg_stand", "learner=ppo", "robot.contact_solver=pinocchio"],
    )
    ratio = per_robot["pinrl_us"] / balance[b]["pinrl_us"]
    rows.append(("leg_stand (Pinocchio's ADMM robot by robot)", b, per_robot["pinrl_us"],
                 balance[b]["pinrl_us"], ratio))  # fmt: skip
    results["contact"] = [dict(zip(("what", "batch", "us", "leg_balance_us", "ratio"), r,
                                   strict=True)) for r in rows]  # fmt: skip
    return [
        "| contact stepping | batch | µs/env-step | leg_balance µs | ratio | target |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
        *(f"| {w} | {b} | {us:.2f} | {lb:.2f} | {r:.1f}× | {target(w, b)} |"
          for w, b, us, lb, r in rows),
    ]  # fmt: skip


def target(what: str, batch: int) -> str:
    """The contact table's target cell: the batched step's, at the batch sizes people run."""
    return "≤ 8× at B ≥ 1024" if "batched" in what and batch >= 1024 else "–"


def gymnasium_pendulum(batch: int, steps: int, repeat: int) -> float | None:
    """µs per env-step of gymnasium's Pendulum-v1 (one env, or SyncVectorEnv of ``batch``)."""
    try:
        import gymnasium as gym
    except ImportError:
        return None
    if batch == 1:
        env = gym.make("Pendulum-v1")
        env.reset(seed=0)
        action = np.array([0.5], dtype=np.float32)

        def run():
            for _ in range(steps):
                env.step(action)
    else:
        env = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")] * batch)
        env.reset(seed=0)
        action = np.full((batch, 1), 0.5, dtype=np.float32)

        def run():
            for _ in range(steps):
                env.step(action)

    us = best_time(run, repeat) / (steps * batch) * 1e6
    env.close()
    return us


TARGETS = {"b1": 4.0, "batch": 40.0, "lqr": 1.5}
"""The targets of the three ratios of :func:`ratio_table` (one B = 1 run may take up to 4× the
numpy loop: no kernel imitates another library's roundings to be faster there)."""


def ratio_table(results: dict, sim_time: float, batch: int, repeat: int) -> list[str]:
    """The learning runs against the plain numpy loop (timed here) and against the LQR run."""
    from framework.tools.bench_reference import paper_loop, reference_config

    cfg = reference_config(sim_time)
    numpy_s = best_time(lambda: paper_loop(cfg, 0), repeat)

    def numpy_beside(run: dict) -> float:
        """The numpy loop's best beside this run (paper_run's ``beside``), where it was timed:
        the two in the same minutes, so a slow spell of the machine slows both."""
        return min(run["beside_s"]) if run.get("beside_s") else numpy_s

    lqr, rows = results["lqr"], []
    for key, label in (("paper", ""), ("paper_torch", ", learner.kernel=torch (the reference)")):
        run = results.get(key, {})
        if 1 in run:
            rows.append((f"one paper run{label} / the numpy loop",
                         run[1]["wall_s"] / numpy_beside(run[1]), TARGETS["b1"]))  # fmt: skip
        if batch in run and batch != 1:
            rows += [
                (f"{batch} seeds in one batch{label} / one numpy run",
                 run[batch]["wall_s"] / numpy_beside(run[batch]), TARGETS["batch"]),
                (f"{batch}-seed paper run{label} / {batch}-seed LQR run",
                 run[batch]["wall_s"] / lqr[batch]["wall_s"], TARGETS["lqr"]),
            ]  # fmt: skip
    notes = []
    if 1 in results.get("paper_torch", {}) and rbf_fused.available():  # the default runs fused:
        # what the loop times leave out, its set-up (the C extension loads)
        extra = setup_seconds([], repeat) - setup_seconds(["learner.kernel=torch"], repeat)
        paper = results["paper"][1]
        with_setup = (paper["wall_s"] + extra) / numpy_beside(paper)
        rows.insert(1, ("the same, with the fused kernel's extra set-up counted", with_setup,
                        TARGETS["b1"]))  # fmt: skip
        results["fused_extra_setup_s"] = extra
        notes = [f"the default (learner.kernel=auto: fused) sets up {extra:.3f} s longer than the "
                 "torch kernel in a new process (its C extension loads)", ""]  # fmt: skip
    results["reference"] = {"numpy_loop_s": numpy_s, "ratios": {r[0]: r[1] for r in rows}}
    beside = ", ".join(f"{numpy_beside(run[b]):.3f}" for key, run in results.items()
                       if key.startswith("paper") and isinstance(run, dict)
                       for b in run)  # fmt: skip
    return [
        f"plain numpy + pin.aba loop of the paper's learner (framework/tools/bench_reference.py),"
        f" {sim_time:g} s, one seed: {numpy_s:.3f} s alone; beside each paper row, the ratios' "
        f"baseline: {beside} s",
        "",
        *notes,
        "| ratio | measured | target |",
        "| --- | ---: | ---: |",
        *(f"| {name} | {value:.2f}× | ≤ {target:g}× |" for name, value, target in rows),
    ]


def setup_seconds(overrides: list[str], repeat: int = 3) -> float:
    """Seconds ``build`` of a one-seed paper run takes in a new process (imports excluded), the
    best of ``repeat`` processes."""
    code = (
        "import sys, time\n"
        "from framework.config import compose_train_config\n"
        "from framework.trainer import build\n"
        "t0 = time.perf_counter()\n"
        "build(compose_train_config(sys.argv[1:]))\n"
        "print(time.perf_counter() - t0)\n"
    )
    runs = [subprocess.run([sys.executable, "-c", code, *overrides], capture_output=True,
                           text=True, check=True) for _ in range(repeat)]  # fmt: skip
    return min(float(r.stdout.split()[-1]) for r in runs)


def learner_table(results: dict, repeat: int, steps: int) -> list[str]:
    """The MLP learners' µs per env-step against plain torch nets (bench_learners.py)."""
    from framework.tools.bench_learners import learner_rows

    rows = learner_rows(repeat, steps)
    results["learners"] = rows
    return [
        "| learner (preset), B × K | pinrl act + update µs/env-step | plain torch µs | ratio "
        "| target |",
        "| --- | ---: | ---: | ---: | ---: |",
        *(f"| {r['learner']} ({r['preset']}), {r['members']} × {r['robots']} | "
          f"{r['pinrl_us']:.2f} | {r['plain_us']:.2f} | {r['ratio']:.2f}× | ≤ 2× |"
          for r in rows),
    ]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-bench``."""
    return run_command("pinrl-bench", lambda: _main(argv))


def _main(argv: list[str] | None) -> int | None:
    p = CommandParser(prog="pinrl-bench", description=__doc__.splitlines()[0])
    p.add_argument("--sim-time", type=float, default=120.0, help="s simulated per paper run")
    p.add_argument(
        "--batch", type=positive_int, default=1024, help="seeds in the batched paper run"
    )
    p.add_argument(
        "--env-batches",
        type=positive_ints,
        default="1,1024,8192",
        help="batch sizes for env stepping",
    )
    p.add_argument("--env-steps", type=int, default=200, help="control steps per env timing")
    p.add_argument(
        "--env-robots",
        default="pendulum,leg_swing,leg_balance,leg_stand",
        help="robots for env stepping (leg_stand: the foot on the batched contact solver; "
        "with leg_balance, a table of their ratio)",
    )
    p.add_argument("--plant-robots", default="pendulum,leg_balance",
                   help="robots of the randomised-plant table (empty: none)")  # fmt: skip
    p.add_argument("--repeat", type=int, default=3, help="timings per row; the best is kept")
    p.add_argument("--learner-steps", type=positive_int, default=128,
                   help="control steps per learner timing (PPO updates every 64)")  # fmt: skip
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--no-runs", action="store_true",
                   help="no learning runs: only the env-stepping and learner tables")  # fmt: skip
    args = p.parse_args(argv)

    results: dict = {
        "host": {
            "machine": platform.machine(),
            "processor": platform.processor() or "unknown",
            "cpus": torch.get_num_threads(),
            "torch": torch.__version__,
            "pinocchio": pin.__version__,
        },
        "env": {},
    }
    lines = [
        "| what | batch | wall (s) | env-steps/s | success rate | median failures "
        "| evaluation (s) | evaluation / wall |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    runs = [("paper run", "paper", [], (1, args.batch)),
            ("paper run, learner.kernel=torch (the reference)", "paper_torch",
             ["learner.kernel=torch"], (1, args.batch)),
            ("LQR reference", "lqr", ["experiment=lqr_pendulum"], (1, args.batch))]  # fmt: skip
    if args.no_runs:
        runs, lines = [], []
    from framework.tools.bench_reference import paper_loop, reference_config

    ref = reference_config(args.sim_time)
    numpy_loop = lambda: paper_loop(ref, 0)  # noqa: E731  (the ratios' baseline)
    for label, key, overrides, batches in runs:
        results[key] = {}
        for b in batches:
            # the best of --repeat runs (the numpy loop's timing is too): this shared machine
            # only ever slows a run down, by up to ~20 % over minutes
            r = paper_run(
                b, args.sim_time, overrides, args.repeat, beside=numpy_loop if b == 1 else None
            )
            results[key][b] = r
            lines.append(
                f"| {label}, {args.sim_time:g} s | {b} | {r['wall_s']:.2f} | "
                f"{r['env_steps_per_s']:,.0f} | {r['success_rate']:.2f} | "
                f"{r['failures_median']:g} | {r['eval_s']:.2f} | {r['eval_ratio']:.1%} |"
            )
    lines += [
        "",
        "| env stepping (RK4) | batch | pinrl µs/env-step | raw ABA µs | pinrl / raw "
        "| TorchRL EnvBase.step µs | gymnasium Pendulum-v1 µs |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    robots = args.env_robots.split(",")
    for r in [*robots, *(x for x in args.plant_robots.split(",") if x)]:
        if r not in ROBOTS.names():
            raise UsageError(f"--env-robots={r!r} is unknown; allowed: {', '.join(ROBOTS.names())}")
    if unknown := [r for r in robots if r not in ROBOTS.names()]:
        allowed = ", ".join(ROBOTS.names())
        raise UsageError(f"--env-robots={unknown[0]!r} is unknown; allowed: {allowed}")
    for robot in robots:
        # the pendulum under the default config; other robots under PPO (any dimension, and
        # no linearisation needed); only the env is timed
        overrides = [] if robot == "pendulum" else [f"robot={robot}", "learner=ppo"]
        results["env"][robot] = {}
        for b in args.env_batches:
            steps = max(2, args.env_steps // max(1, b // 1024))
            r = env_stepping(b, steps, args.repeat, overrides)
            gym_us = None
            if robot == "pendulum":
                gym_us = gymnasium_pendulum(min(b, 1024), max(2, steps // 4), args.repeat)
            r["gymnasium_us"] = gym_us
            results["env"][robot][b] = r
            gym_cell = "–" if robot != "pendulum" else "n/a" if gym_us is None else (
                f"{gym_us:.2f}" + (" (1024)" if b > 1024 else "")
            )  # fmt: skip
            lines.append(
                f"| {robot} | {b} | {r['pinrl_us']:.3f} | {r['raw_aba_us']:.3f} | "
                f"{r['ratio_to_raw']:.2f}× | {r['torchrl_step_us']:.3f} | {gym_cell} |"
            )
    if {"leg_stand", "leg_balance"} <= set(robots):
        lines += ["", *contact_table(results, args.env_batches, args.env_steps, args.repeat)]
    if plant_robots := [r for r in args.plant_robots.split(",") if r]:
        from framework.tools.bench_plants import plant_table

        b = max(args.env_batches)
        steps = max(2, args.env_steps // max(1, b // 1024))
        lines += ["", *plant_table(results, plant_robots, b, steps, args.repeat, env_stepping)]
    if not args.no_runs:
        from framework.tools.bench_stages import stage_table

        lines += ["", *ratio_table(results, args.sim_time, args.batch, args.repeat)]
        lines += ["", *stage_table(results, args.batch, min(args.sim_time, 20.0))]
    lines += ["", *learner_table(results, args.repeat, args.learner_steps)]
    h = results["host"]
    print(f"pinrl-bench on {h['machine']} ({h['processor']}), {h['cpus']} torch threads, "
          f"torch {h['torch']}, pinocchio {h['pinocchio']}")  # fmt: skip
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)

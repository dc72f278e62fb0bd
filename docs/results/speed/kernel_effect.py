"""The effect of an opt-in ``learner.kernel`` (numpy or fused) on an experiment's results.

20 seeds (100–119, not the ones the kernels were written on), the experiment's sim_time, in
one batch per kernel, against the torch kernel: how many seeds fail at exactly the same
steps, how far the final weights are apart, and each kernel's success and basin (the share of
the test starts the learned controller holds, over the LQR's).

    OMP_NUM_THREADS=1 .venv/bin/python docs/results/speed/kernel_effect.py fused [experiment]
"""

import json
import sys
from datetime import date
from pathlib import Path

from framework.config import compose_train_config
from framework.control.evaluation import evaluate_run
from framework.trainer import train

kernel = sys.argv[1] if len(sys.argv) > 1 else "fused"
experiment = sys.argv[2] if len(sys.argv) > 2 else "paper_pendulum"
over = [f"experiment={experiment}", "num_seeds=20", "seed=100", "log.progress=false",
        "log.members=0"]  # fmt: skip
a = train(compose_train_config(over))
b = train(compose_train_config([*over, f"learner.kernel={kernel}"]))
basin_a, basin_b = evaluate_run(a), evaluate_run(b)
out = {
    "kernel": kernel,
    "experiment": experiment,
    "seeds": "100-119",
    "sim_time": a.cfg.sim_time,
    "identical_failure_steps": sum(x == y for x, y in zip(a.failure_steps, b.failure_steps)),
    "failures_torch": a.failures.tolist(),
    f"failures_{kernel}": b.failures.tolist(),
    "success_torch": sum(a.success()),
    f"success_{kernel}": sum(b.success()),
    "basin_vs_lqr_median_torch": basin_a["basin_vs_lqr_median"],
    f"basin_vs_lqr_median_{kernel}": basin_b["basin_vs_lqr_median"],
    "max_abs_critic_weight_diff": (a.learner.critic_weight - b.learner.critic_weight)
    .abs()
    .max()
    .item(),
    "max_abs_actor_weight_diff": (a.learner.actor_weight - b.learner.actor_weight)
    .abs()
    .max()
    .item(),
    "wall_s_torch": a.wall_time,
    f"wall_s_{kernel}": b.wall_time,
}
text = json.dumps(out)
print(text)
name = f"{kernel}_kernel_effect_{experiment}_{date.today()}.json"
Path(__file__).with_name(name).write_text(text + "\n")

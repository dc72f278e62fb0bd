"""The effect of ``learner.kernel=numpy`` on the paper run's results, against the torch kernel.

20 seeds (100–119, not the ones the kernel was written on), 120 s each, in one batch per kernel:
how many seeds fail at exactly the same steps, and how far the final weights are apart.

    OMP_NUM_THREADS=1 .venv/bin/python docs/results/speed/numpy_kernel_effect.py
"""

import json

from framework.config import compose_train_config
from framework.trainer import train

over = ["num_seeds=20", "seed=100", "sim_time=120", "log.progress=false", "log.members=0"]
a = train(compose_train_config(over))
b = train(compose_train_config([*over, "learner.kernel=numpy"]))
out = {
    "seeds": "100-119",
    "sim_time": 120,
    "identical_failure_steps": sum(x == y for x, y in zip(a.failure_steps, b.failure_steps)),
    "failures_torch": a.failures.tolist(),
    "failures_numpy": b.failures.tolist(),
    "success_torch": sum(a.success()),
    "success_numpy": sum(b.success()),
    "max_abs_critic_weight_diff": (a.learner.critic_weight - b.learner.critic_weight)
    .abs()
    .max()
    .item(),
    "max_abs_actor_weight_diff": (a.learner.actor_weight - b.learner.actor_weight)
    .abs()
    .max()
    .item(),
}
print(json.dumps(out))

"""The bench's stage table: where a paper run's loop time goes, per control step.

A shorter run of the same config with a :class:`framework.stages.StageTimer` in the loop
(its laps cost ~1 µs a step, so the headline rows are timed without it). The features row is
one φ(x) of the run's whole batch, timed alone, by the passes the run used (torch's, or the C
of the fused kernel): the part of the learner's time the
basis takes (the update computes φ(x') once a step; φ(x) is reused from it). Evaluation is
the basin and LQR evaluation every run adds after its loop, from the headline runs.
"""

from __future__ import annotations

import time

import torch

from framework.config import compose_train_config
from framework.stages import STAGES, StageTimer
from framework.trainer import train
from learners import rbf_fused


def stage_us(batch: int, sim_time: float, kernel: str = "torch") -> dict[str, float]:
    """µs per control step of each stage of a paper run of ``batch`` seeds with
    ``learner.kernel``, and of its features."""
    cfg = compose_train_config(
        [f"num_seeds={batch}", f"sim_time={sim_time}", "log.progress=false", "log.members=1",
         f"learner.kernel={kernel}"]
    )  # fmt: skip
    timer = StageTimer()
    result = train(cfg, timer=timer)
    per_step = {s: timer.seconds[s] / cfg.steps * 1e6 for s in STAGES}
    learner, env = result.learner, result.env
    features, compiled = getattr(learner, "features", None), getattr(learner, "_fused", None)
    obs = env.robot.observation(result.q, result.v).contiguous()
    if compiled is not None:  # the fused kernel's own φ
        out = torch.empty(len(obs), features.num_features, dtype=torch.float64)
        features = lambda x: compiled.lib.rbf_features(  # noqa: E731
            compiled._ref, x.data_ptr(), len(x), out.data_ptr()
        )
    if features is not None:
        features(obs)
        reps = max(20, 20000 // batch)
        t0 = time.perf_counter()
        for _ in range(reps):
            features(obs)
        per_step["features"] = (time.perf_counter() - t0) / reps * 1e6
    per_step["total"] = sum(per_step[s] for s in STAGES)
    return per_step


def stage_table(results: dict, batch: int, sim_time: float = 20.0) -> list[str]:
    """Markdown rows: µs per control step per stage at B = 1 and B = ``batch``, for the torch
    kernel (the reference) and, where its C extension is built, ``fused`` (the default's)."""
    rows = []
    results["stages"] = {}
    kernels = ("torch", "fused") if rbf_fused.available() else ("torch",)
    for kernel in kernels:
        key = "paper_torch" if kernel == "torch" else "paper"  # the default runs fused
        for b in (1, batch):
            s = stage_us(b, sim_time, kernel)
            results["stages"][f"{kernel} {b}"] = s
            paper = results.get(key, {}).get(b)  # the headline run of this batch, if timed
            eval_us = float("nan")
            if paper:
                steps = paper["env_steps_per_s"] * paper["wall_s"] / b
                eval_us = paper["eval_s"] / steps * 1e6
            feats = s.get("features", float("nan"))
            rows.append(
                f"| {kernel} | {b} | {s['total']:.1f} | {s['physics']:.1f} | {s['learner']:.1f} "
                f"| {feats:.1f} | {s['logging']:.1f} | {s['loop']:.1f} | {eval_us:.1f} |"
            )
    return [
        f"where a paper run's loop time goes ({sim_time:g} s runs with a stage timer; µs per "
        "control step of all B robots; evaluation: after the loop, spread over its steps)",
        "",
        "| learner.kernel | batch | loop | physics | learner | of which features | logging "
        "| rest of loop | evaluation |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        *rows,
    ]

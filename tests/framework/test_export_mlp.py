"""pinrl-export of the MLP actor: C99, TorchScript and ONNX equal the learner's own policy."""

from __future__ import annotations

import ctypes
import warnings
from pathlib import Path

import pytest
import torch

from framework.outputs import write_run
from framework.tools import export
from framework.tools.loaded_run import load_run
from framework.trainer import train
from tests.conftest import train_config
from tests.framework.test_export import CC, compile_c

ACTIVATIONS = ["tanh", "elu", "softplus", "tanh+lqr"]
"""Hidden activations; ``+lqr``: a residual on the leg's LQR (action_offset=lqr)."""


def leg_run(tmp_path_factory, activation: str) -> Path:
    """A short leg_swing run of the MLP learner, random last layers so A(x) is not 0."""
    activation, _, prior = activation.partition("+")
    offset = prior or "equilibrium"
    cfg = train_config("robot=leg_swing", "learner=mlp_actor_critic", "~experiment",
                       "sim_time=0.5", "num_seeds=2", "log.figures=false",
                       "learner.zero_output=false", f"learner.activation={activation}",
                       "learner.hidden=[8,5]", "learner.obs_center=equilibrium",
                       f"learner.action_offset={offset}", "learner.u_max=[40,60,20]")  # fmt: skip
    path = tmp_path_factory.mktemp(f"leg_{activation}_{offset}")
    write_run(train(cfg), path, {"robot": "leg_swing", "learner": "mlp_actor_critic"})
    return path


@pytest.fixture(scope="module", params=ACTIVATIONS)
def exported(request, tmp_path_factory):
    """(the rebuilt run, its C export directory) per hidden activation, member 1."""
    run_dir = leg_run(tmp_path_factory, request.param)
    out = tmp_path_factory.mktemp("c") / "export"
    assert export.main([str(run_dir), "--format", "c", "--member", "1", "--out", str(out)]) == 0
    return load_run(run_dir), run_dir, out


def expected_torque(run, obs: torch.Tensor) -> torch.Tensor:
    """Member 1's learner policy, clipped to the effort limit as the env clips it."""
    with torch.no_grad():
        batch = torch.zeros(run.cfg.num_seeds, obs.shape[1], dtype=torch.float64)
        rows = []
        for x in obs:
            batch[1] = x
            rows.append(run.learner.policy(batch)[1])
    limit = run.env.tau_max
    return torch.maximum(torch.minimum(torch.stack(rows), limit), -limit)


def random_obs(run, n: int = 300) -> torch.Tensor:
    g = torch.Generator().manual_seed(5)
    x = torch.randn(n, run.env.obs_dim, generator=g, dtype=torch.float64)
    return run.learner.obs_center + x * torch.tensor([0.5, 0.5, 0.5, 3, 3, 3], dtype=torch.float64)


def test_c_mlp_controller_equals_the_learner_policy(exported):
    run, _, out = exported
    if CC is None:
        pytest.skip("no C compiler (cc) on PATH")
    compile_c(out, "-shared", "-fPIC", "-o", "lib.so", "pinrl_policy.c", "-lm")
    lib = ctypes.CDLL(str(out / "lib.so"))
    lib.pinrl_policy.restype = None
    obs = random_obs(run)
    got = []
    for row in obs.tolist():
        torque = (ctypes.c_double * 3)()
        lib.pinrl_policy((ctypes.c_double * 6)(*row), torque)
        got.append(list(torque))
    expected = expected_torque(run, obs)
    assert (torch.tensor(got, dtype=torch.float64) - expected).abs().max() <= 1e-9
    assert expected.std(0).min() > 0.1  # a policy that varies with x, not a constant
    header = (out / "pinrl_policy.h").read_text(encoding="ascii")
    assert "q_hip_pitch [rad]" in header and "member 1 of 2" in header


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_torchscript_and_onnx_mlp_equal_the_learner_policy(exported, fmt, tmp_path):
    run, run_dir, _ = exported
    if fmt == "onnx" and export.onnx_missing():
        pytest.skip(export.onnx_missing())
    assert (
        export.main([str(run_dir), "--format", fmt, "--member", "1", "--out", str(tmp_path)]) == 0
    )
    obs = random_obs(run)
    if fmt == "torchscript":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit in torch 2.13
            got = torch.jit.load(str(tmp_path / "policy.pt"))(obs)
    else:
        import onnxruntime as ort

        session = ort.InferenceSession(
            str(tmp_path / "policy.onnx"), providers=["CPUExecutionProvider"]
        )
        got = torch.from_numpy(session.run(None, {"obs": obs.numpy()})[0])
    assert (got - expected_torque(run, obs)).abs().max() <= 1e-9

"""pinrl-export: C99, TorchScript and ONNX controllers equal the torch policy and balance alone."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import pytest
import torch

from framework.outputs import write_run
from framework.tools import export
from framework.tools.loaded_run import closed_loop, load_run, member_policy
from framework.trainer import train
from learners.rbf_policy import RBFPolicy, c_sources
from tests.conftest import train_config

CC = shutil.which("cc")
C_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
BALANCE_SECONDS = 20.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A finished 120 s run of seed 19, which stops failing after ~32 s (README)."""
    result = train(train_config("seed=19", "log.figures=false", "log.members=1"))
    assert result.failures[0] > 0 and result.success() == [True]
    path = tmp_path_factory.mktemp("seed19")
    meta = {"robot": "pendulum", "learner": "rbf_actor_critic", "experiment": "test"}
    write_run(result, path, meta)
    return path


@pytest.fixture(scope="module")
def run(run_dir):
    """The run rebuilt from its checkpoint."""
    return load_run(run_dir)


@pytest.fixture(scope="module")
def states() -> torch.Tensor:
    """1,000 random [x, ẋ]: around the basis box, beyond it, and a few far outside."""
    g = torch.Generator().manual_seed(0)
    x = (torch.rand(1000, 2, generator=g, dtype=torch.float64) * 2 - 1) * torch.tensor(
        [0.6, 3.0], dtype=torch.float64
    )
    x[:10] *= 100.0  # far from every centre: the max-subtracted exponent keeps φ finite
    return x


def compile_c(src_dir: Path, *args: str) -> None:
    """cc with the strict C99 flags; fails the test with the compiler's message."""
    proc = subprocess.run(
        [CC, *C_FLAGS, *args], cwd=src_dir, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def c_export(run_dir, tmp_path_factory) -> Path:
    """pinrl-export --format c into a fresh directory."""
    out = tmp_path_factory.mktemp("c") / "export"
    assert export.main([str(run_dir), "--format", "c", "--out", str(out)]) == 0
    return out


def load_c_policy(src_dir: Path, obs_dim: int = 2):
    """Compile the exported C controller in ``src_dir`` as a shared library; obs [N, d] → u [N, 1]
    through ctypes (skips the test without a C compiler)."""
    if CC is None:
        pytest.skip("no C compiler (cc) on PATH")
    compile_c(src_dir, "-shared", "-fPIC", "-o", "libpolicy.so", "pinrl_policy.c", "-lm")
    lib = ctypes.CDLL(str(src_dir / "libpolicy.so"))
    lib.pinrl_policy.restype = ctypes.c_double
    lib.pinrl_policy.argtypes = [ctypes.POINTER(ctypes.c_double)]

    def policy(obs: torch.Tensor) -> torch.Tensor:
        rows = torch.as_tensor(obs).reshape(-1, obs_dim).tolist()
        return torch.tensor(
            [[lib.pinrl_policy((ctypes.c_double * obs_dim)(*row))] for row in rows],
            dtype=torch.float64,
        )

    return policy


@pytest.fixture(scope="module")
def c_policy(c_export):
    """The exported C controller as a shared library, called through ctypes."""
    return load_c_policy(c_export)


def test_torch_policy_balances_the_pendulum(run):
    r = closed_loop(run, member_policy(run, 0), BALANCE_SECONDS)
    assert r.failure_steps == []
    assert r.q[:, 0].abs().max() < 0.3


def test_c_sources_document_the_controller(c_export, run_dir):
    header = (c_export / "pinrl_policy.h").read_text(encoding="ascii")
    assert "double pinrl_policy(const double *obs);" in header
    assert "obs[0] = x [rad]" in header and "obs[1] = x_dot [rad/s]" in header
    assert "u [N*m]" in header and "seed 19" in header and "member 0 of 1" in header
    assert str(run_dir.resolve()) in header and "dt = 0.01 s" in header
    assert (c_export / "pinrl_policy.c").is_file() and not list(c_export.glob(".*.tmp"))


def test_c_literals_round_trip_the_weights_exactly(c_export, run):
    source = (c_export / "pinrl_policy.c").read_text(encoding="ascii")
    block = re.search(
        r"weight\[PINRL_NUM_FEATURES\]\[PINRL_ACTION_DIM\] = \{(.*?)\};", source, re.S
    )
    values = [float(v) for v in re.findall(r"[-+0-9.eE]+", block.group(1))]
    assert values == run.learner.actor_weight[0, :, 0].tolist()  # bit for bit
    block = re.search(r"centres\[PINRL_NUM_FEATURES\]\[PINRL_OBS_DIM\] = \{(.*?)\};", source, re.S)
    values = [float(v) for v in re.findall(r"[-+0-9.eE]+", block.group(1))]
    assert values == run.learner.features.centres.flatten().tolist()


def test_c_controller_equals_the_torch_policy(c_policy, run, states):
    err = (c_policy(states) - member_policy(run, 0)(states)).abs().max().item()
    assert err <= 1e-9, err


def test_c_header_builds_a_standalone_program(c_export, c_policy, run):
    main_c = c_export / "main.c"
    main_c.write_text(
        '#include <stdio.h>\n#include <stdlib.h>\n#include "pinrl_policy.h"\n'
        "int main(int argc, char **argv)\n{\n    double obs[PINRL_OBS_DIM];\n    int i;\n"
        "    if (argc != 1 + PINRL_OBS_DIM) {\n        return 2;\n    }\n"
        "    for (i = 0; i < PINRL_OBS_DIM; ++i) {\n        obs[i] = strtod(argv[i + 1], NULL);\n"
        '    }\n    printf("%.17g\\n", pinrl_policy(obs));\n    return 0;\n}\n'
    )
    compile_c(c_export, "-o", "policy_cli", "main.c", "pinrl_policy.c", "-lm")
    for x, xdot in [(0.011, 0.001), (-0.23, 0.0), (0.25, -0.8)]:
        out = subprocess.run(
            [str(c_export / "policy_cli"), repr(x), repr(xdot)], capture_output=True, text=True
        )
        obs = torch.tensor([[x, xdot]], dtype=torch.float64)
        assert float(out.stdout) == c_policy(obs).item()
        assert abs(float(out.stdout) - member_policy(run, 0)(obs).item()) <= 1e-9


def test_c_controller_alone_balances_the_pendulum(c_policy, run):
    c = closed_loop(run, c_policy, BALANCE_SECONDS)
    torch_run = closed_loop(run, member_policy(run, 0), BALANCE_SECONDS)
    assert c.failure_steps == []
    assert c.q[:, 0].abs().max() < 0.3
    assert (c.q - torch_run.q).abs().max() < 1e-9  # the same trajectory as the torch policy


def test_torchscript_export_equals_the_torch_policy(run_dir, tmp_path, run, states):
    assert export.main([str(run_dir), "--format", "torchscript", "--out", str(tmp_path)]) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.load(str(tmp_path / "policy.pt"))
    err = (scripted(states) - member_policy(run, 0)(states)).abs().max().item()
    assert err <= 1e-9, err
    assert scripted(states[:1]).shape == (1, 1) and scripted(states).dtype == torch.float64


def test_onnx_export_equals_the_torch_policy(run_dir, tmp_path, run, states):
    pytest.importorskip("onnx", reason="onnx is not installed (pip install onnx onnxruntime)")
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime is not installed")
    assert export.main([str(run_dir), "--format", "onnx", "--out", str(tmp_path)]) == 0
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"))
    got = torch.from_numpy(session.run(None, {"obs": states.numpy()})[0])
    assert got.dtype == torch.float64  # float64 end to end
    err = (got - member_policy(run, 0)(states)).abs().max().item()
    assert err <= 1e-9, err


def test_multi_joint_policy_exports_a_torque_vector(tmp_path):
    if CC is None:
        pytest.skip("no C compiler (cc) on PATH")
    g = torch.Generator().manual_seed(1)
    k, d, nu = 27, 3, 2
    policy = RBFPolicy(
        torch.rand(k, d, generator=g, dtype=torch.float64),
        torch.tensor([3.0, 2.0, 1.5], dtype=torch.float64),
        torch.randn(k, nu, generator=g, dtype=torch.float64),
        u_max=4.0,
        limit=torch.tensor([4.0, 2.5], dtype=torch.float64),
    )
    info = export.ExportInfo(
        run_dir="/nowhere", checkpoint_sha256="0" * 64, robot="arm", learner="rbf_actor_critic",
        seed=0, member=0, num_seeds=1, dt=0.01, obs_names=["q_a", "q_b", "v_a"],
        obs_units=["rad", "rad", "rad/s"], action_names=["u_a", "u_b"],
        action_units=["N*m", "N*m"], obs_is_q_v=True, effort_limit=[4.0, 2.5],
    )  # fmt: skip
    for name, text in c_sources(policy, info).items():
        (tmp_path / name).write_text(text)
    assert (
        "void pinrl_policy(const double *obs, double *torque);"
        in (tmp_path / "pinrl_policy.h").read_text()
    )
    compile_c(tmp_path, "-shared", "-fPIC", "-o", "lib.so", "pinrl_policy.c", "-lm")
    lib = ctypes.CDLL(str(tmp_path / "lib.so"))
    lib.pinrl_policy.restype = None
    x = torch.randn(200, d, generator=g, dtype=torch.float64)
    got = []
    for row in x.tolist():
        out = (ctypes.c_double * nu)()
        lib.pinrl_policy((ctypes.c_double * d)(*row), out)
        got.append(list(out))
    expected = policy(x)
    assert (torch.tensor(got, dtype=torch.float64) - expected).abs().max() <= 1e-9
    assert expected[:, 1].abs().max() <= 2.5  # clipped to the smaller effort limit


@pytest.mark.parametrize(
    "args,expected",
    [
        (["{missing}", "--format", "c"], "does not exist"),
        (["{empty}", "--format", "c"], "has no checkpoint.pt"),
        (["{run}", "--format", "matlab"],
         "--format='matlab' is unknown; allowed: c, torchscript, onnx"),
        (["{run}", "--format", "c", "--member", "3"],
         "--member=3 is invalid; allowed: 0 (num_seeds=1)"),
        (["{run}"], "the following arguments are required: --format"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(args, expected, run_dir, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    paths = {"missing": tmp_path / "nope", "empty": tmp_path / "empty", "run": run_dir}
    out = tmp_path / "out"
    argv = [a.format(**paths) for a in args] + ["--out", str(out)]
    assert export.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pinrl-export: error: ") and err.count("\n") == 1, err
    assert expected in err
    assert not out.exists()


def test_a_learner_without_export_policy_is_refused(tmp_path, capsys):
    cfg = train_config("learner=lqr", "sim_time=0.1", "log.figures=false")
    write_run(train(cfg), tmp_path / "run", {"robot": "pendulum", "learner": "lqr"})
    assert export.main([str(tmp_path / "run"), "--format", "c", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        "pinrl-export: error: learner 'lqr' has no export_policy; allowed: a learner that "
        "defines export_policy\n"
    )
    assert not (tmp_path / "o").exists()


def test_a_residual_rbf_run_is_refused(tmp_path, capsys):

    cfg = train_config("experiment=pendulum_robust", "learner.action_offset=lqr", "sim_time=0.1")
    write_run(train(cfg), tmp_path / "run", {"robot": "pendulum", "learner": "rbf_actor_critic"})
    assert export.main([str(tmp_path / "run"), "--format", "c", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "learner.action_offset='lqr'" in err
    assert not (tmp_path / "o").exists()


def test_failed_export_leaves_no_partial_file(run_dir, tmp_path, monkeypatch):
    def half_written(policy, path, states):
        path.write_bytes(b"partial")
        raise RuntimeError("disk full")

    monkeypatch.setattr(export, "write_torchscript", half_written)
    with pytest.raises(RuntimeError, match="disk full"):
        export.main([str(run_dir), "--format", "torchscript", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def balance_run_dir(tmp_path_factory) -> Path:
    """A finished experiment=pendulum_balance run of seed 4242 (300 s), a seed never tuned on."""
    from framework.control.evaluation import evaluate_run

    result = train(train_config("experiment=pendulum_balance", "seed=4242", "log.figures=false",
                                "log.members=1", "checkpoint_every=0"))  # fmt: skip
    path = tmp_path_factory.mktemp("balance")
    meta = {"robot": "pendulum", "learner": "rbf_actor_critic", "experiment": "pendulum_balance"}
    write_run(result, path, meta, evaluate_run(result))
    return path


def test_exported_c_controller_alone_balances_from_starts_spread_over_the_grid(
    balance_run_dir, tmp_path
):
    import json

    from framework.config import EvalConfig
    from framework.control.closed_loops import held_from
    from framework.evaluation_starts import test_starts

    out = tmp_path / "export"
    assert export.main([str(balance_run_dir), "--format", "c", "--out", str(out)]) == 0
    c_controller = load_c_policy(out)

    run = load_run(balance_run_dir)
    starts = test_starts(EvalConfig(), run.robot)  # the 11 × 11 grid, |x| ≤ 0.25, |ẋ| ≤ 1
    held_c, held_torch = held_from(
        run.env, [(c_controller, 1), (member_policy(run, 0), 1)], starts, 5.0
    )  # fmt: skip
    assert torch.equal(held_c, held_torch)  # the C controller holds exactly the same starts
    summary = json.loads((balance_run_dir / "summary.json").read_text())
    assert held_c.double().mean().item() == pytest.approx(summary["basin"][0])
    assert summary["basin_vs_lqr"][0] >= 0.8  # and that is ≥ 80 % of the LQR's


def test_a_swingup_sac_policy_exports_as_c_equal_to_the_torch_policy(tmp_path):
    # the swing-up's observation (cos θ, sin θ, θ̇) and SAC's mean action u_max·tanh(loc(x))
    opts = ("learner=sac", "robot.task=swingup", "env.dt=0.05", "sim_time=3", "log.members=1",
            "learner.warmup_steps=20", "learner.batch_size=16", "learner.hidden=[16,16]",
            "eval.enabled=false", "log.figures=false")  # fmt: skip
    result = train(train_config(*opts, "num_seeds=2"))
    write_run(result, tmp_path / "run", {"robot": "pendulum", "learner": "sac",
                                         "experiment": "test"})  # fmt: skip
    out = tmp_path / "export"
    assert export.main([str(tmp_path / "run"), "--format", "c", "--member", "1",
                        "--out", str(out)]) == 0  # fmt: skip
    g = torch.Generator().manual_seed(2)
    theta = (torch.rand(500, generator=g, dtype=torch.float64) * 2 - 1) * torch.pi
    rate = torch.randn(500, generator=g, dtype=torch.float64) * 4
    x = torch.stack((torch.cos(theta), torch.sin(theta), rate), -1)
    expected = member_policy(load_run(tmp_path / "run"), 1)(x)
    assert expected.abs().max() > 0.1  # a policy that acts, not one that is zero
    err = (load_c_policy(out, obs_dim=3)(x) - expected).abs().max().item()
    assert err <= 1e-9, err


def test_check_runs_the_compiled_c_alone_on_the_model_and_on_perturbed_plants(
    balance_run_dir, tmp_path, capsys
):
    import json

    if CC is None:
        pytest.skip("no C compiler (cc) on PATH")
    out = tmp_path / "checked"
    args = [str(balance_run_dir), "--format", "c", "--out", str(out), "--check", "--perturb",
            "mass=0.8,1.2", "latency=0.01", "--plants", "2"]  # fmt: skip
    assert export.main(args) == 0
    report = json.loads((out / "check.json").read_text())
    summary = json.loads((balance_run_dir / "summary.json").read_text())
    assert report["same_starts_held"] and report["same_fraction_held_per_plant"]
    assert report["basin_c"] == pytest.approx(summary["basin"][0])
    assert report["basin_perturbed_c"] == report["basin_perturbed_torch"]
    assert 0 < report["basin_perturbed_lqr"] <= 1
    assert report["eval_perturb"]["mass"] == [0.8, 1.2]
    assert "the C alone holds" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, expected",
    [
        (["--format", "torchscript", "--check"], "--check is invalid with --format=torchscript"),
        (["--format", "c", "--perturb", "mass=0.9,1.1"], "--perturb and --plants are invalid"),
        (["--format", "c", "--check", "--perturb", "mass=0,1"], "--perturb mass=[0.0, 1.0]"),
    ],
)
def test_check_bad_input_is_one_line_and_writes_nothing(run_dir, tmp_path, extra, expected,
                                                       capsys):  # fmt: skip
    out = tmp_path / "none"
    assert export.main([str(run_dir), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0] and not out.exists()

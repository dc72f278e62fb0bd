"""log.backend: TensorBoard and W&B (offline) through TorchRL's loggers, read back from disk."""

from __future__ import annotations

import csv
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))
COMMON = ["experiment=pendulum_ppo", "sim_time=3", "num_seeds=3", "log.members=2",
          "log.scalars_every=50", "log.progress=false", "eval.grid_points=3"]  # fmt: skip


def train(tmp: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([PINRL_TRAIN, *COMMON, *args, f"hydra.run.dir={tmp / 'run'}"],
                          cwd=tmp, capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})})  # fmt: skip


def metrics_column(run: Path, member: int, column: str) -> dict[int, float]:
    with open(run / "metrics.csv") as f:
        return {int(r["step"]): float(r[column]) for r in csv.DictReader(f)
                if int(r["member"]) == member}  # fmt: skip


@pytest.fixture(scope="module")
def tensorboard_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("tb")
    proc = train(tmp, "log.backend=tensorboard", "log.lqr_reference=false")
    assert proc.returncode == 0, proc.stderr
    return tmp / "run"


def accumulator(path: Path) -> EventAccumulator:
    ea = EventAccumulator(str(path), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    ea.Reload()
    return ea


def test_tensorboard_has_the_learning_signals_as_metrics_csv_has_them(tensorboard_run):
    ea = accumulator(tensorboard_run / "tensorboard")
    tags = set(ea.Tags()["scalars"])
    for i in (0, 1):
        for signal in ("value", "td_error", "noise_std", "u", "failures", "success_so_far"):
            assert f"member_{i}/{signal}" in tags
    assert "member_2/value" not in tags  # log.members=2
    for column, tag in (("value", "value"), ("td_error", "td_error"), ("u", "u")):
        csv_values = metrics_column(tensorboard_run, 1, column)
        events = ea.Scalars(f"member_1/{tag}")
        assert [e.step for e in events] == [0, 50, 100, 150, 200, 250]
        for e in events:  # TensorBoard stores float32
            assert e.value == pytest.approx(csv_values[e.step], rel=1e-6, abs=1e-6)
    failures = [e.value for e in ea.Scalars("member_0/failures")]
    assert failures == sorted(failures) and failures[-1] > 0  # counted so far, it only grows
    for signal in ("value", "td_error", "noise_std"):
        assert {f"seeds/{signal}_q10", f"seeds/{signal}_q50", f"seeds/{signal}_q90"} <= tags
    summary = json.loads((tensorboard_run / "summary.json").read_text())
    (rate,) = ea.Scalars("summary/success_rate")
    assert rate.value == summary["success_rate"] and rate.step == summary["steps"]
    figures = {p.stem for p in (tensorboard_run / "figures").glob("*.png")}
    assert {t.removeprefix("figures/") for t in ea.Tags()["images"]} == figures


def test_tensorboard_has_the_config_as_hyperparameters(tensorboard_run):
    from tensorboard.plugins.hparams import plugin_data_pb2

    (sub,) = [p for p in (tensorboard_run / "tensorboard").iterdir() if p.is_dir()]
    ea = accumulator(sub)
    content = ea.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    data = plugin_data_pb2.HParamsPluginData.FromString(content)
    hparams = data.session_start_info.hparams
    assert hparams["sim_time"].number_value == 3.0
    assert hparams["learner.name"].string_value == "ppo"
    assert hparams["robot.name"].string_value == "pendulum"


def wandb_records(path: Path):
    """The protobuf Records of an offline W&B run file: W&B's transaction log is LevelDB's log
    format (a 7-byte ``:W&B`` header, 32 KiB blocks of checksum, length, type, data)."""
    from wandb.proto import wandb_internal_pb2

    data, block = path.read_bytes(), 32768
    ident, magic, _ = struct.unpack("<4sHB", data[:7])
    assert (ident, magic) == (b":W&B", 0xBEE1)
    pos, parts = 7, b""
    while pos + 7 <= len(data):
        left = block - pos % block
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7]) if left >= 7 else (0, 0, 0)
        if length == 0 and kind == 0:  # the padding at a block's end
            pos += left
            continue
        chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
        parts = chunk if kind in (1, 2) else parts + chunk  # FULL, FIRST; MIDDLE, LAST
        if kind in (1, 4):
            record = wandb_internal_pb2.Record()
            record.ParseFromString(parts)
            yield record


def test_wandb_runs_offline_and_keeps_the_scalars_and_config(tmp_path):
    proc = train(tmp_path, "log.backend=wandb", "log.figures=false", "eval.enabled=false",
                 env={"WANDB_MODE": "offline"})  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (path,) = (tmp_path / "run" / "wandb").glob("offline-run-*/run-*.wandb")  # for wandb sync
    keys, config, values = set(), {}, []
    for record in wandb_records(path):
        kind = record.WhichOneof("record_type")
        if kind == "history":
            items = {i.key or "/".join(i.nested_key): i.value_json for i in record.history.item}
            keys |= set(items)
            if "member_1/value" in items:
                values.append((int(items["member_1/step"]), float(items["member_1/value"])))
        elif kind == "config":
            config.update({i.key or "/".join(i.nested_key): json.loads(i.value_json)
                           for i in record.config.update})  # fmt: skip
    assert {"member_0/value", "member_0/success_so_far", "seeds/success_so_far"} <= keys
    assert config["sim_time"] == 3.0 and config["learner.name"] == "ppo"
    csv_values = metrics_column(tmp_path / "run", 1, "value")
    assert [k for k, _ in values] == [0, 50, 100, 150, 200, 250]
    assert all(v == pytest.approx(csv_values[k], rel=1e-9) for k, v in values)  # csv: %.10g


def test_an_unknown_or_missing_backend_is_one_line_and_writes_nothing(tmp_path, reliability):
    bad = train(tmp_path, "log.backend=mlflow")
    reliability("pinrl-train log.backend=mlflow", "exit 2, one line, nothing written",
                bad.stderr.strip())  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr
    assert "log.backend='mlflow' is invalid; allowed: csv, tensorboard, wandb" in bad.stderr
    shadow = tmp_path / "shadow" / "tensorboard"  # a tensorboard that does not import
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('not installed here')\n")
    missing = train(tmp_path, "log.backend=tensorboard", env={"PYTHONPATH": str(shadow.parent)})
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1, missing.stderr
    assert "allowed: csv, or install it: pip install 'pinrl[tensorboard]'" in missing.stderr
    reliability(
        "pinrl-train log.backend=tensorboard, tensorboard not importable",
        "exit 2, one line naming the extra, nothing written",
        missing.stderr.strip(),
    )
    assert not (tmp_path / "run").exists()


def test_headless_chromium_shows_the_run_in_tensorboard_served_on_localhost(tensorboard_run):
    """tensorboard_shot serves the run's logs on 127.0.0.1 and Chromium renders its scalars
    dashboard: TensorBoard's orange bar on top and the run's curves (its orange-red line)."""
    from PIL import Image

    from framework.tools.tensorboard_shot import BROWSERS, main

    if not any(shutil.which(b) for b in BROWSERS):
        pytest.skip("no headless browser")
    png = tensorboard_run / "tensorboard.png"
    assert main([str(tensorboard_run), "--out", str(png), "--tags", "member_0"]) == 0
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)

    def pixels(colour, region, tol):
        return int((np.abs(region - np.array(colour)).sum(-1) < tol).sum())

    assert pixels((245, 124, 0), rgb[:60], 40) > 0.5 * 60 * rgb.shape[1]  # the header bar
    assert pixels((255, 112, 67), rgb[200:], 60) > 500  # the curves were drawn

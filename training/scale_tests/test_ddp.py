"""Data parallel training under torchrun (gloo, 2 processes on the CPU) on the real subset: the same
parameters as one process with the same global batch, resume under DDP continues the same run,
and device selection picks the CPU here."""
import json
import os
import socket
import subprocess

import pytest
import torch

from conftest import PYTHON, REPO
from equidiff import distributed

TRAIN = os.path.join(REPO, "training", "train.py")


def tiny_config(path, datasets, **extra):
    conf = {"model": {"hidden_dim": 16, "channels": 16, "blocks": 1, "heads": 2, "gat_heads": 2,
                      "parameterisation": "cv_residual", "gat_edges": 5},
            "train": [datasets["train"]], "val": [datasets["val"]],
            "seed": 7, "lr": 1e-3, "ema": 0.999, "clip": 1.0, "batch": 32, "steps": 5, "threads": 1,
            "mirror_prob": 0.5, "history_noise_m": 0.05, "weight_decay": 0.01,
            "log_every": 1, "checkpoint_every": 5, "val_samples": 8, "val_draws": 2, "val_ddim_steps": 2}
    conf.update(extra)
    with open(path, "w") as f:
        json.dump(conf, f)
    return str(path)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def train(config, out, nproc=1, *args):
    if nproc == 1:
        cmd = [PYTHON, TRAIN]
    else:   # --redirects/--tee: torchrun 1.13's default "0" does not parse on Python 3.11
        cmd = [PYTHON, "-m", "torch.distributed.run", "--nproc_per_node", str(nproc), "--master_addr", "127.0.0.1",
               "--master_port", str(free_port()), "--redirects", "1", "--tee", "1", TRAIN]
    r = subprocess.run(cmd + ["--config", config, "--out", str(out), *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return torch.load(os.path.join(out, "checkpoint.pt"))


def relative_differences(a, b):
    return {n: float((a[n] - b[n]).norm() / max(float(a[n].norm()), 1e-12)) for n in a}


@pytest.fixture(scope="module")
def runs(real_datasets, tmp_path_factory):
    d = tmp_path_factory.mktemp("ddp")
    legacy = tiny_config(d / "legacy.json", real_datasets)
    loader = tiny_config(d / "loader.json", real_datasets, loader_workers=2)
    return {"dir": d, "loader_config": loader,
            "one": train(legacy, d / "one", 1, "--device", "auto"),
            "two": train(legacy, d / "two", 2),
            "two_loader": train(loader, d / "two_loader", 2)}


def test_two_gloo_processes_train_as_one_process(runs):
    one, two = runs["one"], runs["two"]
    assert one["step"] == two["step"] == 5 and two["world_size"] == 2
    for key in ("model", "ema"):
        diff = relative_differences(one[key], two[key])
        worst = max(diff, key=diff.get)
        assert diff[worst] < 1e-5, (key, worst, diff[worst])
    # The run moved (the trained weights are away from their EMA, which lags behind them): the
    # comparison is not between two untouched initialisations.
    assert max(relative_differences(one["model"], one["ema"]).values()) > 1e-3
    log = open(os.path.join(runs["dir"], "two", "train.log")).read()
    assert "2 process(es), precision fp32, global batch 32 (16 per process)" in log
    assert log.count("step 1/5 loss") == 1      # rank 0 logs, the other rank does not


def test_resume_under_ddp_continues_the_same_run(runs):
    out = runs["dir"] / "resumed"
    state = train(runs["loader_config"], out, 2, "--stop_at", "2")
    assert state["step"] == 2
    del state["world_size"]   # a checkpoint of the trainer before this change has no world size
    torch.save(state, os.path.join(out, "checkpoint.pt"))
    resumed = train(runs["loader_config"], out, 2)
    whole = runs["two_loader"]
    assert resumed["step"] == whole["step"] == 5
    for key in ("model", "ema"):
        for name in whole[key]:
            assert torch.equal(resumed[key][name], whole[key][name]), (key, name)
    assert torch.equal(resumed["gen"], whole["gen"]) and resumed["best_score"] == whole["best_score"]
    log = open(os.path.join(out, "train.log")).read()
    assert "stopped at step 2 (--stop_at)" in log and "resumed at step 2 (2 process(es)" in log
    assert log.rstrip().endswith("done")


def test_device_auto_picks_the_cpu_here(runs):
    log = open(os.path.join(runs["dir"], "one", "train.log")).read()
    expected = "cuda:0" if torch.cuda.is_available() else "cpu"
    assert f"device {expected}, 1 process(es)" in log
    if not torch.cuda.is_available():
        assert distributed.pick_device("auto") == torch.device("cpu")
        with pytest.raises(RuntimeError, match="no CUDA device"):
            distributed.pick_device("cuda")
        with pytest.raises(ValueError, match="needs --device cuda"):
            distributed.pick_precision("bf16", torch.device("cpu"))
    assert distributed.pick_precision("auto", torch.device("cpu")) == "fp32"
    assert distributed.pick_precision("auto", torch.device("cuda")) == "bf16"
    with pytest.raises(ValueError, match="auto, cpu or cuda"):
        distributed.pick_device("gpu")


def test_a_batch_that_does_not_split_evenly_is_refused():
    rt = distributed.Runtime(torch.device("cpu"), rank=1, world=3)
    assert rt.shard(12) == slice(4, 8)
    with pytest.raises(ValueError, match="multiple of the number of processes"):
        rt.shard(32)

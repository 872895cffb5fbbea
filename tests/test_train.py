"""Short real training runs on a small preset (a few seconds each on two cores)."""
import csv
import math
import os
import signal
import time
import subprocess
import sys

import pytest
import torch

from torch.utils.data import DataLoader

from export.data.sources import SyntheticValidation
from export.model import IResNet
from export.train import train, validate
from tests.conftest import REPO

SMALL = ["--preset", "eighth", "--crop", "64", "128", "--batch", "2", "--workers", "0",
         "--val-count", "4", "--no-progress", "--seed", "1", "--lr", "1e-3"]


def read_log(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


def test_twenty_steps_lower_the_loss(tmp_path):
    checkpoint = tmp_path / "run.pt"
    # No curriculum (full resolution from the start): the loss keeps one definition.
    state = train([*SMALL, "--steps", "20", "--val-every", "20", "--curriculum-steps", "1",
                   "--checkpoint", str(checkpoint)])
    assert state["step"] == 20 and checkpoint.is_file()
    rows = read_log(tmp_path / "run.csv")
    assert len(rows) == 20 and rows[-1]["val_epe"] != ""
    # The same fixed validation scenes, scored by the untrained network (same seed, same init).
    torch.manual_seed(1)
    untrained = IResNet("eighth")
    loader = DataLoader(SyntheticValidation(4, (64, 128)), batch_size=4)
    before = validate(untrained, loader, torch.device("cpu"), 1)["epe"]
    assert state["validation"]["epe"] < before
    losses = [float(r["loss"]) for r in rows]
    assert all(math.isfinite(x) for x in losses)  # per-batch losses are too noisy to rank


def test_resume_continues_the_step_count_and_log(tmp_path):
    checkpoint = tmp_path / "run.pt"
    train([*SMALL, "--steps", "3", "--val-every", "100", "--checkpoint", str(checkpoint)])
    first = torch.load(checkpoint, weights_only=False)
    with open(tmp_path / "run.csv", "a") as log:  # a row the checkpoint never saw
        log.write("4,0,0,0,0,0,,,\n")
    state = train([*SMALL, "--steps", "5", "--val-every", "100", "--checkpoint",
                   str(checkpoint), "--resume", str(checkpoint)])
    assert state["step"] == 5
    assert [int(r["step"]) for r in read_log(tmp_path / "run.csv")] == [1, 2, 3, 4, 5]
    resumed = torch.load(checkpoint, weights_only=False)
    assert resumed["recipe"]["steps"] == 5  # a resumed run may be extended
    assert {**resumed["recipe"], "steps": 3} == first["recipe"]
    assert not torch.equal(resumed["model"]["des_net.conv3.0.weight"],
                           first["model"]["des_net.conv3.0.weight"])


def test_resume_may_change_the_schedule_and_the_data_mix(tmp_path):
    checkpoint = tmp_path / "run.pt"
    train([*SMALL, "--steps", "1", "--val-every", "100", "--checkpoint", str(checkpoint)])
    first = torch.load(checkpoint, weights_only=False)["recipe"]
    assert first["data"] == ["synthetic"]
    state = train(["--no-progress", "--workers", "0", "--val-count", "4", "--steps", "2",
                   "--val-every", "100", "--checkpoint", str(checkpoint), "--resume",
                   str(checkpoint), "--data", "synthetic@3", "photos@1", "--milestones", "1",
                   "--crop", "64", "192"])
    resumed = torch.load(checkpoint, weights_only=False)
    assert state["step"] == 2
    assert resumed["recipe"] == {**first, "steps": 2, "milestones": [1],
                                 "data": ["synthetic@3", "photos@1"], "crop": (64, 192)}
    assert resumed["optimizer"]["param_groups"][0]["lr"] == first["lr"] / 2


def test_time_budget_stops_the_run(tmp_path):
    state = train([*SMALL, "--steps", "100000", "--minutes", "0.05", "--val-every", "100000",
                   "--checkpoint", str(tmp_path / "run.pt")])
    assert 0 < state["step"] < 100000


def test_two_processes_with_distributed_data_parallel(tmp_path):
    checkpoint = tmp_path / "ddp.pt"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
               "--master_port", "29531", "-m", "export.train", *SMALL, "--batch", "1",
               "--steps", "3", "--val-every", "100", "--checkpoint", str(checkpoint)]
    result = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    saved = torch.load(checkpoint, weights_only=False)
    assert saved["step"] == 3
    assert "module." not in next(iter(saved["model"]))  # plain weights, loadable anywhere


@pytest.mark.parametrize("workers, to_group", [(0, False), (1, True)])
def test_sigterm_saves_a_checkpoint_and_stops(tmp_path, workers, to_group):
    # to_group: the signal reaches the data worker too, as Ctrl-C or `kill -- -PGID` does.
    checkpoint = tmp_path / "run.pt"
    command = [sys.executable, "-m", "export.train", *SMALL, "--workers", str(workers),
               "--steps", "100000", "--val-every", "100000", "--checkpoint", str(checkpoint)]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    log = tmp_path / "run.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not log.exists() or len(read_log(log)) < 2):
        time.sleep(0.5)
    if to_group:
        os.killpg(process.pid, signal.SIGTERM)
    else:
        process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=120) == 0, process.stderr.read()[-2000:]
    saved = torch.load(checkpoint, weights_only=False)
    assert 2 <= saved["step"] < 100000
    assert [int(r["step"]) for r in read_log(log)][-1] == saved["step"]


def test_init_takes_every_tensor_that_fits_and_reports_the_rest(tmp_path, capsys):
    narrow = IResNet("eighth")
    torch.save({"model": narrow.state_dict()}, tmp_path / "narrow.pt")
    state = train([*SMALL, "--preset", "eighth-drs-half", "--steps", "1", "--val-every", "1",
                   "--init", str(tmp_path / "narrow.pt"), "--checkpoint", str(tmp_path / "w.pt")])
    assert state["step"] == 1
    wide = torch.load(tmp_path / "w.pt", weights_only=False)["model"]
    # One step of Adam moves each weight by about the learning rate (1e-3) at most.
    stem = "stem.conv1.0.weight"
    assert (wide[stem] - narrow.state_dict()[stem]).abs().max() < 2e-3
    assert "tensors left at their initialisation (drs_net." in capsys.readouterr().out


def test_a_bf16_run_learns_in_float32_losses_and_keeps_the_flag_when_resumed(tmp_path):
    checkpoint = tmp_path / "bf16.pt"
    state = train([*SMALL, "--steps", "12", "--val-every", "12", "--curriculum-steps", "1",
                   "--bf16", "--checkpoint", str(checkpoint)])
    rows = read_log(tmp_path / "bf16.csv")
    losses = [float(r["loss"]) for r in rows]
    assert all(math.isfinite(v) for v in losses) and math.isfinite(state["validation"]["epe"])
    saved = torch.load(checkpoint, weights_only=False)
    assert saved["recipe"]["bf16"] is True
    assert all(t.dtype == torch.float32 for t in saved["model"].values())
    resumed = train(["--resume", str(checkpoint), "--steps", "13", "--checkpoint",
                     str(checkpoint), "--workers", "0", "--no-progress", "--val-count", "4"])
    assert resumed["step"] == 13
    assert torch.load(checkpoint, weights_only=False)["recipe"]["bf16"] is True


def test_the_paper_preset_defaults_to_the_papers_recipe_and_flags_replace_it():
    from export.recipe import PAPER_RECIPE, parse_args, recipe_from_args

    recipe = recipe_from_args(parse_args(["--preset", "paper"]))
    assert (recipe.lr, recipe.milestones, recipe.steps) == (1e-4, [20000, 35000, 50000], 65000)
    assert (recipe.crop, recipe.batch, recipe.adam_eps) == ((256, 576), 4, 1e-4)
    recipe.milestones.append(1)  # a copy: the paper's recipe is not changed
    assert PAPER_RECIPE.milestones == [20000, 35000, 50000]
    custom = recipe_from_args(parse_args(["--preset", "paper", "--lr", "3e-4", "--crop", "128",
                                          "320"]))
    assert custom.lr == 3e-4 and custom.crop == (128, 320) and custom.steps == 65000
    ours = recipe_from_args(parse_args(["--preset", "eighth"]))
    assert ours.lr == 2e-4 and ours.crop == (192, 384) and ours.adam_eps == 1e-8


def test_stop_on_signals_collects_them_and_restores_the_handlers():
    import signal

    from export.train import stop_on_signals

    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as requested:
        # The handler called as Python calls it, not by a real signal: late in the whole
        # suite, with the engines' thread pools of earlier tests alive, a SIGTERM sent to
        # this process crashed it (a real SIGTERM to a real run: the subprocess tests here).
        signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
        assert requested == [signal.SIGTERM, signal.SIGINT]
    assert signal.getsignal(signal.SIGTERM) is before

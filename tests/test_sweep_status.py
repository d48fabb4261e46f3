"""A sweep's plain-line progress for log files: the last validation step read from a child's log."""

import io
import os
import time
from types import SimpleNamespace

import pytest
import torch

from intentlab.epoch_line import epoch_line
from intentlab.progress import EpochSummary
from intentlab.sweep_status import RunningChild, Throttle, last_step, status_line

EPOCH = (
    "epoch {e}/10000 step {s} (1144s): train/loss=1409.9559 val/fg_ari=0.0011 val/loss=1998.1051\n"
)


def test_last_step_is_the_last_validation_line_of_the_log(tmp_path):
    log = tmp_path / "ours-seed0.log"
    assert last_step(log) is None  # not written yet
    log.write_text("$ intentlab fit ...\nSeed set to 0\n")
    assert last_step(log) is None  # started, no validation yet
    log.write_text(
        "$ intentlab fit ...\n"
        + EPOCH.format(e=19, s=1000)
        + "UserWarning: something about step 5000 \n"  # not a validation line
        + EPOCH.format(e=37, s=2000)
        + "$ intentlab fit ... --ckpt_path last\n"  # resumed: the step it resumed from
    )
    assert last_step(log) == 2000


def test_last_step_reads_only_the_tail_of_a_long_log(tmp_path):
    log = tmp_path / "long.log"
    log.write_text(EPOCH.format(e=1, s=1000) + "x" * 200_000 + "\n" + EPOCH.format(e=2, s=3000))
    assert last_step(log) == 3000


def test_status_line_counts_and_each_running_child(tmp_path):
    log = tmp_path / "op3-seed1.log"
    log.write_text(EPOCH.format(e=55, s=3000))
    now = time.time()
    running = [
        RunningChild("op3-seed1", now - 41 * 60, log),
        RunningChild("ours-seed1", now - 90, tmp_path / "missing.log"),
    ]
    line = status_line("table1", total=9, done=2, failed=1, left=4, running=running, now=now)
    clock = time.strftime("%H:%M:%S", time.localtime(now))
    assert line == (
        f"[{clock}] table1: 2 of 9 done, 1 failed, 4 to run; "
        "running: op3-seed1 (41 min, step 3000), ours-seed1 (2 min)"
    )
    assert status_line("t", 1, 1, 0, 0, [], now=now).endswith("t: 1 of 1 done, 0 failed, 0 to run")


def test_throttle_is_due_on_a_change_or_after_its_interval_only():
    throttle = Throttle(every_s=600)
    assert throttle.due((0, 2, 0, 4), now=1000.0)  # first time
    assert not throttle.due((0, 2, 0, 4), now=1599.0)  # nothing changed, interval not passed
    assert throttle.due((1, 1, 0, 4), now=1599.5)  # a child finished
    assert not throttle.due((1, 1, 0, 4), now=2199.0)  # 599.5 s after the last shown
    assert throttle.due((1, 1, 0, 4), now=2199.5)  # 600 s after it


def test_the_line_a_child_prints_is_the_line_the_status_reads(tmp_path, capsys):
    assert epoch_line(
        19, 10000, 1000, 1144.4, {"val/fg_ari": 0.00114, "train/loss": 1409.95594}
    ) == ("epoch 19/10000 step 1000 (1144s): train/loss=1409.9559 val/fg_ari=0.0011")
    trainer = SimpleNamespace(
        progress_bar_callback=None,
        sanity_checking=False,
        global_rank=0,
        current_epoch=36,
        max_epochs=10000,
        global_step=2000,
        callback_metrics={"val/loss": torch.tensor(1998.1), "train/loss": 1.5, "lr": 0.001},
    )
    EpochSummary().on_validation_epoch_end(trainer, None)
    printed = capsys.readouterr().out
    assert printed.startswith("epoch 37/10000 step 2000 (") and "lr=" not in printed
    assert printed.rstrip().endswith("train/loss=1.5000 val/loss=1998.1000")
    log = tmp_path / "child.log"
    log.write_text(EPOCH.format(e=19, s=1000) + printed)
    assert last_step(log) == 2000


def test_a_command_writing_to_a_file_turns_mlflows_download_bar_off(monkeypatch, capsys):
    from intentlab.commands import DOWNLOAD_BAR, main

    monkeypatch.delenv(DOWNLOAD_BAR, raising=False)
    monkeypatch.setattr("sys.stderr", io.StringIO())  # not a terminal
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    assert os.environ[DOWNLOAD_BAR] == "false"
    monkeypatch.setenv(DOWNLOAD_BAR, "true")  # the user's own choice is kept
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    assert os.environ[DOWNLOAD_BAR] == "true"

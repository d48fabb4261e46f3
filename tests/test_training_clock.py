"""The training time over a fit's attempts: kept in checkpoints, added back on a resume."""

import math
from types import SimpleNamespace

import pytest

from intentlab.training_clock import TrainingClock


def test_a_resumed_clock_adds_the_earlier_attempts_seconds(monkeypatch):
    now = [1000.0]
    monkeypatch.setattr("intentlab.training_clock.time.time", lambda: now[0])
    first = TrainingClock()
    assert first.elapsed() == 0.0  # not started
    first.on_fit_start(None, None)
    now[0] += 250.0
    saved = first.state_dict()
    assert saved == {"seconds": 250.0, "complete": True}
    resumed = TrainingClock()  # a new process, restored from the checkpoint
    resumed.load_state_dict(saved)
    now[0] += 3600.0  # the machine was off
    resumed.on_fit_start(None, None)
    now[0] += 40.0
    assert resumed.elapsed() == 290.0  # 250 + 40, not the hour between
    resumed.on_fit_end(SimpleNamespace(loggers=[], global_rank=0), None)  # no logger to tag
    now[0] += 500.0  # the final test
    assert resumed.elapsed() == 290.0 and resumed.state_dict() == {
        "seconds": 290.0,
        "complete": True,
    }


@pytest.mark.parametrize("bad", [None, -1.0, math.nan, "12", math.inf])
def test_a_damaged_seconds_field_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match=r"callbacks.TrainingClock.seconds = .*damaged"):
        TrainingClock().load_state_dict({"seconds": bad})


def test_a_resume_from_a_checkpoint_without_a_clock_tags_a_lower_bound_now_and_later(
    monkeypatch, capsys
):
    """The earlier attempts' time is unknown: the seconds since the resume go to their own tag, a
    lower bound, so they are not shown as the whole training."""
    now = [0.0]
    monkeypatch.setattr("intentlab.training_clock.time.time", lambda: now[0])
    tags, deleted = [], []
    on_run = {"train_time_s": "50.0"}  # an earlier attempt's, with a clock
    client = SimpleNamespace(
        set_tag=lambda *a: tags.append(a),
        get_run=lambda run_id: SimpleNamespace(data=SimpleNamespace(tags=on_run)),
        delete_tag=lambda *a: deleted.append(a),
    )
    monkeypatch.setattr(
        "intentlab.tracking.mlflow_logger",
        lambda trainer: SimpleNamespace(run_id="r", experiment=client),
    )
    trainer = SimpleNamespace(ckpt_path="last.ckpt", global_rank=0)
    clock = TrainingClock()  # Lightning restores no state: the checkpoint has none
    clock.on_fit_start(trainer, None)
    assert "last.ckpt holds no training clock" in capsys.readouterr().err
    now[0] += 100.0
    clock.on_save_checkpoint(trainer, None, {})
    saved = clock.state_dict()
    assert saved == {"seconds": 100.0, "complete": False}
    assert tags == [("r", "train_time_partial_s", "100.0")]
    assert deleted == [("r", "train_time_s")]  # it would outrank the lower bound in the report
    again = TrainingClock()  # resumed from that checkpoint: still unknown
    again.load_state_dict(saved)
    again.on_fit_start(trainer, None)
    now[0] += 5.0
    again.on_fit_end(trainer, None)
    assert tags[1:] == [("r", "train_time_partial_s", "105.0")]
    assert again.state_dict() == {"seconds": 105.0, "complete": False}
    fresh = TrainingClock()  # a fit from scratch tags as before
    fresh.on_fit_start(SimpleNamespace(ckpt_path=None, global_rank=0), None)
    now[0] += 7.0
    fresh.on_fit_end(SimpleNamespace(ckpt_path=None, global_rank=0), None)
    assert tags[2:] == [("r", "train_time_s", "7.0")]


def test_a_damaged_complete_field_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"callbacks.TrainingClock.complete = 'yes'.*damaged"):
        TrainingClock().load_state_dict({"seconds": 1.0, "complete": "yes"})

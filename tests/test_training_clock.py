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
    assert saved == {"seconds": 250.0}
    resumed = TrainingClock()  # a new process, restored from the checkpoint
    resumed.load_state_dict(saved)
    now[0] += 3600.0  # the machine was off
    resumed.on_fit_start(None, None)
    now[0] += 40.0
    assert resumed.elapsed() == 290.0  # 250 + 40, not the hour between
    resumed.on_fit_end(SimpleNamespace(loggers=[], global_rank=0), None)  # no logger to tag
    now[0] += 500.0  # the final test
    assert resumed.elapsed() == 290.0 and resumed.state_dict() == {"seconds": 290.0}


@pytest.mark.parametrize("bad", [None, -1.0, math.nan, "12", math.inf])
def test_a_damaged_seconds_field_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match=r"callbacks.TrainingClock.seconds = .*damaged"):
        TrainingClock().load_state_dict({"seconds": bad})

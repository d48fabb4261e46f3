"""Options renamed for one vocabulary (README, "Conventions"): the old name still works, with a
DeprecationWarning naming the new one; old and new set differently is an error naming both."""

from pathlib import Path

import pytest

from datamodules.predict_the_goal import PredictTheGoalDataModule
from datamodules.reach import ReachDataModule
from datamodules.traffic import TrafficDataModule
from datamodules.video import VideoDataModule


@pytest.mark.parametrize("module", [PredictTheGoalDataModule, ReachDataModule, VideoDataModule])
def test_data_dir_is_the_cache_dir(module, tmp_path):
    with pytest.warns(
        DeprecationWarning, match=r"data\.data_dir is deprecated: it is now data\.cache_dir"
    ):
        dm = module(data_dir=str(tmp_path / "old"))
    assert dm.hparams.cache_dir == str(tmp_path / "old") and dm.hparams.data_dir is None
    assert Path(dm.cache.folder).parent == tmp_path / "old"


def test_the_traffic_modules_data_dir_is_the_highd_dir(tmp_path):
    with pytest.warns(
        DeprecationWarning, match=r"data\.data_dir is deprecated: it is now data\.highd_dir"
    ):
        dm = TrafficDataModule(data_dir=str(tmp_path))
    assert dm.hparams.highd_dir == str(tmp_path) and dm.cache is None
    assert dm.data_folder == tmp_path


def test_h5_path_is_the_towel_pick_file(tmp_path):
    with pytest.warns(
        DeprecationWarning, match=r"data\.h5_path is deprecated: it is now data\.towel_pick_file"
    ):
        dm = VideoDataModule(h5_path=str(tmp_path / "v.h5"))
    assert dm.hparams.towel_pick_file == str(tmp_path / "v.h5") and dm.h5_file == tmp_path / "v.h5"


def test_old_and_new_name_set_differently_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"data\.data_dir is the old name of data\.cache_dir"):
        PredictTheGoalDataModule(data_dir="a", cache_dir="b")

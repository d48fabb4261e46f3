"""``intentlab data NAME [--field value ...]``: generate (or verify) a data set's cache explicitly.

NAME is ``goal`` (Predict-the-Goal), ``reach`` (MuJoCo reach demonstrations), ``traffic``
(highway recordings in the HighD schema), ``aircraft`` (terminal-airspace tracks flown in BlueSky,
in the aircraft track files' layout) or ``video`` (BAIR-style pushing videos in the towel_pick HDF5
layout); the fields are the DataModule's constructor arguments, e.g.
``intentlab data reach --num_configs 468``, ``intentlab data traffic --recordings 5``,
``intentlab data aircraft --recordings 4`` or ``intentlab data video --episodes 64``.
"""

from __future__ import annotations

import sys

from jsonargparse import ArgumentParser

DATASETS = {
    "goal": "datamodules.predict_the_goal.PredictTheGoalDataModule",
    "reach": "datamodules.reach.ReachDataModule",
    "traffic": "datamodules.traffic.TrafficDataModule",
    "aircraft": "datamodules.aircraft.AircraftDataModule",
    "video": "datamodules.video.VideoDataModule",
}


def main(argv: list[str] | None = None) -> None:
    import importlib

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in DATASETS:
        raise SystemExit(f"usage: intentlab data {{{','.join(DATASETS)}}} [--field value ...]")
    module_name, class_name = DATASETS[argv[0]].rsplit(".", 1)
    cls = getattr(importlib.import_module(module_name), class_name)
    parser = ArgumentParser(
        prog=f"intentlab data {argv[0]}", description=(cls.__doc__ or "").split("\n\n")[0]
    )
    # the constructor's arguments as top-level options: --field value
    parser.add_class_arguments(cls)
    config = parser.parse_args(argv[1:])  # --help lists them with their descriptions
    datamodule = cls(**config.as_dict())
    datamodule.prepare_data()
    folder = getattr(datamodule, "data_folder", None) or datamodule.cache.folder
    print(f"{argv[0]}: {folder} (fingerprint {datamodule.fingerprint})")

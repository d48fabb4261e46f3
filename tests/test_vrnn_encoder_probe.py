"""scripts/vrnn_encoder_probe.py: on a VRNN checkpoint whose encoder's output ELUs are saturated
the probe reads every output unit saturated and no spread of the features over the clips, while
the decoder still responds; a healthy encoder's features spread; a file that is not a Lightning
fit's checkpoint is refused naming the field."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import vrnn_encoder_probe  # noqa: E402
from test_discovery_probe import video  # noqa: E402

from lightning_modules.conditional_vrnn import ConditionalVRNN

SETTINGS = dict(
    latent_dim=4, hidden=8, image_size=16, decoder_channels=4, geco_target=[[0, -100.0]]
)


def checkpoint(tmp_path: Path, name: str, saturated: bool) -> Path:
    torch.manual_seed(0)
    model = ConditionalVRNN(**SETTINGS)
    if saturated:
        with torch.no_grad():
            model.encoder.net[-2].bias.fill_(-60.0)
    data = dict(towel_pick_file=str(video(tmp_path / "v.h5", masks=False)), image_size=16)
    data.update(context=1, rollout=2, batch_size=2, cache_dir=str(tmp_path))
    path = tmp_path / f"{name}.ckpt"
    torch.save(
        {
            "state_dict": model.state_dict(),
            "hyper_parameters": dict(model.hparams),
            "datamodule_hyper_parameters": data,
        },
        path,
    )
    return path


def test_a_saturated_encoder_reads_no_spread_and_a_healthy_one_does(tmp_path):
    dead = vrnn_encoder_probe.probe(checkpoint(tmp_path, "dead", saturated=True), clips=8)
    assert dead["clips"] == 2  # the tiny file's two test episodes
    assert [index for index, _, _ in dead["elu"]] == [1, 3, 5, 7, 9, 12]  # 5 convs, the Linear
    assert dead["elu"][-1][2] == 1.0  # every output unit at ELU's -1
    assert dead["features_spread"] < 1e-6  # no frame reaches the posterior or the LSTM
    assert dead["decoder_change"] > 1e-3  # the decoder still responds: the encoder is the cause
    healthy = vrnn_encoder_probe.probe(checkpoint(tmp_path, "healthy", saturated=False), clips=8)
    assert healthy["features_spread"] > 1e-4 and healthy["elu"][-1][2] < 1.0


def test_a_file_without_the_fits_settings_is_refused_naming_the_field(tmp_path):
    path = tmp_path / "bare.ckpt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(ValueError, match="bare.ckpt: no 'hyper_parameters'"):
        vrnn_encoder_probe.probe(path, clips=8)

"""scripts/decoder_oracle.py: each slot's latent is a hand-checkable summary of one ground-truth
segment, too many segments for the slots is refused naming the count, and a run logs fg-ARI /
NLL and its figure as one MLflow run."""

import math
import sys
from pathlib import Path

import mlflow
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import decoder_oracle  # noqa: E402
import discovery_probe  # noqa: E402
from test_discovery_probe import restore_tracking_uri, video  # noqa: E402, F401

from lightning_modules.object_centric_ssm import ObjectCentricSSM


def test_segment_latents_by_hand():
    frames = torch.full((1, 3, 4, 4), 0.5)
    labels = torch.zeros(1, 4, 4, dtype=torch.long)
    frames[0, :, 0, :2] = torch.tensor([1.0, 0.0, 0.0]).view(3, 1)  # red, top row, columns 0-1
    labels[0, 0, :2] = 7
    z = decoder_oracle.segment_latents(frames, labels, slots=3)
    assert z.shape == (1, 3, decoder_oracle.FEATURES)
    # the object: x in linspace(-1, 1, 4) at columns 0, 1 -> centroid -2/3, spread 1/3; row 0 -> -1
    expected = torch.tensor([1.0, -2 / 3, -1.0, 1 / 3, 0.0, 2 / 16, 1.0, 0.0, 0.0])
    torch.testing.assert_close(z[0, 1], expected)
    # the table: 14 pixels; the x values of all 16 sum to 0, so theirs sum to +4/3
    assert z[0, 0, 0] == 1.0
    torch.testing.assert_close(z[0, 0, 1], torch.tensor(4 / 3 / 14))
    torch.testing.assert_close(z[0, 0, 5], torch.tensor(14 / 16))
    torch.testing.assert_close(z[0, 0, 6:], torch.full((3,), 0.5))
    assert torch.equal(z[0, 2], torch.zeros(decoder_oracle.FEATURES))  # no third segment


def test_orientation_adds_the_covariance_that_tells_the_diagonals_apart():
    frames = torch.full((2, 3, 4, 4), 0.5)
    labels = torch.zeros(2, 4, 4, dtype=torch.long)
    labels[0, [0, 1, 2, 3], [0, 1, 2, 3]] = 1  # the main diagonal: y grows with x
    labels[1, [0, 1, 2, 3], [3, 2, 1, 0]] = 1  # the other one
    plain = decoder_oracle.segment_latents(frames, labels, slots=2)
    z = decoder_oracle.segment_latents(frames, labels, slots=2, orientation=True)
    assert z.shape == (2, 2, decoder_oracle.FEATURES + 1)
    torch.testing.assert_close(z[..., : decoder_oracle.FEATURES], plain)
    torch.testing.assert_close(plain[0, 1], plain[1, 1])  # without it the bars are one answer
    # coordinates -1, -1/3, 1/3, 1 along both axes: covariance (1 + 1/9) * 2 / 4 = 5/9, and -5/9
    torch.testing.assert_close(z[:, 1, -1], torch.tensor([5 / 9, -5 / 9]))


def test_segment_latents_refuses_more_segments_than_slots():
    labels = torch.tensor([[[0, 1], [2, 3]]])
    with pytest.raises(ValueError, match="3 foreground segments; --slots must be >= 4"):
        decoder_oracle.segment_latents(torch.zeros(1, 3, 2, 2), labels, slots=3)


def test_oracle_logs_metrics_and_figure(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    figure = tmp_path / "oracle.png"
    argv = ["decoder_oracle.py", "--video", str(video(tmp_path / "v.h5", masks=True))]
    argv += ["--steps", "4", "--eval-every", "2", "--batch", "2", "--slots", "2"]
    argv += ["--decoder-channels", "4", "--eval-frames", "6", "--figure", str(figure)]
    monkeypatch.setattr(sys, "argv", argv)
    decoder_oracle.main()
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["ocssm-decoder-oracle"], output_format="list")
    assert [m.step for m in client.get_metric_history(run.info.run_id, "fg_ari")] == [2, 4]
    # a mixture NLL per frame is bounded below by every one of its 16 x 16 x 3 values at
    # -log(0.09), the smaller sigma's density peak
    nll = client.get_metric_history(run.info.run_id, "nll")[-1].value
    assert 16 * 16 * 3 * math.log(0.09) <= nll < float("inf")
    assert {a.path for a in client.list_artifacts(run.info.run_id)} == {"slots_oracle.png"}
    beside = tmp_path / "mlruns" / "artifacts" / "ocssm-decoder-oracle" / run.info.run_id
    assert (beside / "artifacts" / "slots_oracle.png").is_file()  # beside the store, not ./mlruns
    assert figure.stat().st_size > 0
    # the end scores the objects by elongation: the tiny video's 5 x 5 squares are round
    logged = client.get_run(run.info.run_id).data.metrics
    assert set(k for k in logged if k.startswith("object_iou_elongation_")) == {
        "object_iou_elongation_1.0-1.5"
    }


def test_saved_decoder_loads_into_the_probe_and_a_mismatch_is_named(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    saved = tmp_path / "oracle" / "decoder.pt"
    argv = ["decoder_oracle.py", "--video", str(video(tmp_path / "v.h5", masks=True))]
    argv += ["--steps", "2", "--eval-every", "2", "--batch", "2", "--slots", "2"]
    argv += ["--decoder-channels", "4", "--eval-frames", "4", "--save-decoder", str(saved)]
    monkeypatch.setattr(sys, "argv", argv)
    decoder_oracle.main()
    assert saved.exists() and not saved.with_name("decoder.pt.partial").exists()
    assert [f.name for f in saved.parent.iterdir()] == ["decoder.pt"]  # no temporary file left

    def model(latent_dim: int) -> ObjectCentricSSM:
        return ObjectCentricSSM(
            slots=2, latent_dim=latent_dim, image_size=16, decoder_channels=4, decoder_kernel=3
        )

    fitting = model(decoder_oracle.FEATURES)
    discovery_probe.load_decoder(fitting.decoder, saved)
    state = torch.load(saved, weights_only=True)
    for name, tensor in fitting.decoder.state_dict().items():
        assert torch.equal(tensor, state[name]), name
    with pytest.raises(SystemExit, match="decoder.pt: does not fit.*--latent-dim"):
        discovery_probe.load_decoder(model(8).decoder, saved)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit, match="--decoder-from=.*junk.pt is not a readable checkpoint"):
        discovery_probe.load_decoder(model(8).decoder, junk)


def test_frozen_decoder_keeps_its_weights_while_inference_trains(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    file, saved = video(tmp_path / "v.h5", masks=True), tmp_path / "decoder.pt"
    argv = ["decoder_oracle.py", "--video", str(file), "--steps", "2", "--eval-every", "2"]
    argv += ["--batch", "2", "--slots", "3", "--decoder-channels", "4", "--eval-frames", "4"]
    monkeypatch.setattr(sys, "argv", [*argv, "--save-decoder", str(saved)])
    decoder_oracle.main()
    built, initial = [], {}

    def build(**kw):
        built.append(ObjectCentricSSM(**kw))
        initial.update({n: t.clone() for n, t in built[-1].state_dict().items()})
        return built[-1]

    monkeypatch.setattr(discovery_probe, "ObjectCentricSSM", build)
    probe = ["discovery_probe.py", "--video", str(file), "--steps", "3", "--eval-every", "3"]
    probe += ["--batch", "2", "--slots", "3", "--latent-dim", str(decoder_oracle.FEATURES)]
    probe += ["--eval-frames", "4", "--hidden", "8", "--decoder-channels", "4"]
    probe += ["--refinement-channels", "4", "--decoder-first-layer", "factorised"]
    probe += ["--decoder-from", str(saved)]
    monkeypatch.setattr(sys, "argv", [*probe, "--freeze-decoder"])
    discovery_probe.main()
    state = torch.load(saved, weights_only=True)
    for name, tensor in built[0].decoder.state_dict().items():
        assert torch.equal(tensor, state[name]), name
    after = built[0].state_dict()
    moved = [
        n for n in after if n.startswith("refinement") and not torch.equal(after[n], initial[n])
    ]
    assert moved  # inference trained its own parameters
    monkeypatch.setattr(sys, "argv", [*probe[:-2], "--freeze-decoder"])
    with pytest.raises(SystemExit, match="--freeze-decoder needs --decoder-from"):
        discovery_probe.main()


def test_gradient_inference_lowers_the_map_objective_and_leaves_the_decoder():
    torch.manual_seed(0)
    decoder = decoder_oracle.SpatialBroadcastDecoder(decoder_oracle.FEATURES, 8, 4, kernel_size=3)
    before = {n: t.clone() for n, t in decoder.state_dict().items()}
    frames = torch.rand(2, 3, 8, 8)
    log_sigmas = decoder_oracle.slot_log_sigmas(3)

    def objective(z):
        rgb, mask_logprobs = decoder_oracle.decode(decoder, z)
        nll = decoder_oracle.gaussian_mixture_nll(frames, rgb, mask_logprobs, log_sigmas)
        return (nll.sum() + 0.5 * z.pow(2).sum()).item()

    start = torch.randn(2, 3, decoder_oracle.FEATURES, generator=torch.Generator().manual_seed(0))
    found = decoder_oracle.gradient_inference(decoder, frames, slots=3, steps=30, seed=0)
    assert found.shape == start.shape and not found.requires_grad
    with torch.no_grad():
        assert objective(found) < objective(start) - 1.0
    assert all(p.requires_grad for p in decoder.parameters())
    for name, tensor in decoder.state_dict().items():
        assert torch.equal(tensor, before[name]), name


def test_latent_noise_is_added_in_training_and_scored_on_a_fixed_draw(monkeypatch, tmp_path):
    latents = torch.arange(12.0).view(2, 2, 3)
    assert decoder_oracle.noisy(latents, 0.0) is latents
    torch.manual_seed(0)
    drawn = torch.stack([decoder_oracle.noisy(latents, 0.5) - latents for _ in range(2000)])
    assert abs(drawn.mean().item()) < 0.02 and abs(drawn.std().item() - 0.5) < 0.02
    uri = f"sqlite:///{tmp_path}/mlruns/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    argv = ["decoder_oracle.py", "--video", str(video(tmp_path / "v.h5", masks=True))]
    argv += ["--steps", "2", "--eval-every", "2", "--batch", "2", "--slots", "2"]
    argv += ["--decoder-channels", "4", "--eval-frames", "4"]
    monkeypatch.setattr(sys, "argv", [*argv, "--latent-noise", "-0.1"])
    with pytest.raises(SystemExit, match="--latent-noise -0.1: a standard deviation"):
        decoder_oracle.main()
    monkeypatch.setattr(sys, "argv", [*argv, "--latent-noise", "0.2"])
    decoder_oracle.main()
    client = mlflow.tracking.MlflowClient(uri)
    (run,) = mlflow.search_runs(experiment_names=["ocssm-decoder-oracle"], output_format="list")
    clean = client.get_metric_history(run.info.run_id, "nll")[-1].value
    noisy = client.get_metric_history(run.info.run_id, "noisy_nll")[-1].value
    assert [m.step for m in client.get_metric_history(run.info.run_id, "noisy_fg_ari")] == [2]
    assert noisy != clean  # a different input: the noisy draw is really decoded

"""scripts/inference_gap.py: reads a discovery-probe state back with its typed arguments, scores it
refined for other step counts and with its posterior means optimised on the frames (the model
untouched, the objective lower), writes the rows, and refuses bad states naming the file."""

import json
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import discovery_probe  # noqa: E402
import inference_gap  # noqa: E402
from test_discovery_probe import restore_tracking_uri, run_probe, video  # noqa: E402, F401


@pytest.fixture
def state(monkeypatch, tmp_path) -> Path:
    """A probe state after 4 steps (3 slots, latent 4, 2 refinement steps, per pixel; PyTorch's
    init, whose decoder depends on z from the start)."""
    path = tmp_path / "probe.pt"
    file = video(tmp_path / "v.h5", masks=True)
    extra = ["--iterations", "2", "--mixture", "pixel", "--weight-init", "pytorch"]
    run_probe(monkeypatch, tmp_path, file, *extra, "--resume", str(path))
    return path


def run_gap(monkeypatch, *argv: str) -> None:
    monkeypatch.setattr(sys, "argv", ["inference_gap.py", *argv])
    inference_gap.main()


def test_saved_arguments_come_back_typed(state):
    saved = torch.load(state, weights_only=True)
    args = inference_gap.saved_arguments(state, saved)
    assert args.iterations == 2 and args.latent_dim == 4 and args.slots == 3
    assert args.mixture == "pixel" and args.decoder_lr is None and args.keep_optimiser is False
    assert args.geco_target == -6500.0 and isinstance(args.lr, float)
    model = inference_gap.trained_model(state, saved, args, 16)
    assert all(torch.equal(v, saved["model"][k]) for k, v in model.state_dict().items())


def test_optimising_the_means_lowers_the_objective_and_leaves_the_model(state):
    saved = torch.load(state, weights_only=True)
    args = inference_gap.saved_arguments(state, saved)
    frames, _ = discovery_probe.held_out_frames(args.video, 6)
    model = inference_gap.trained_model(state, saved, args, 16)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    mean, std = inference_gap.amortised_posteriors(model, frames, 2, saved["step"])
    assert mean.shape == std.shape == (6, 3, 4) and (std > 0).all()
    kept = inference_gap.optimised_latents(model, frames, mean, std, 4, 30, 0.05, 10)
    assert sorted(kept) == [0, 10, 20, 30] and torch.equal(kept[0], mean)
    losses = [inference_gap.objective(model, frames, kept[n], std, 4).sum().item() for n in kept]
    assert losses[-1] < losses[0] - 1.0  # descended, by more than rounding
    assert all(p.grad is None for p in model.parameters())
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())


def test_objective_is_the_weighted_nll_plus_kl(state):
    saved = torch.load(state, weights_only=True)
    args = inference_gap.saved_arguments(state, saved)
    frames, _ = discovery_probe.held_out_frames(args.video, 2)
    model = inference_gap.trained_model(state, saved, args, 16)
    z, std = torch.zeros(2, 3, 4), torch.ones(2, 3, 4)  # KL(N(0, 1) || N(0, 1)) = 0
    rgb, mask_logprobs = model.decode(z)
    nll = model.image_nll(frames, rgb, mask_logprobs)
    weight = model.geco.weight.item() if model.geco.active(4) else 1.0
    got = inference_gap.objective(model, frames, z, std, 4)
    torch.testing.assert_close(got, weight * nll)
    shifted = inference_gap.objective(model, frames, z + 1.0, std, 4)  # KL 0.5 a dimension
    nll1 = model.image_nll(frames, *model.decode(z + 1.0))
    torch.testing.assert_close(shifted, 0.5 * 12 + weight * nll1)


def test_main_writes_one_row_per_way_of_inferring(monkeypatch, tmp_path, state):
    out = tmp_path / "gap.json"
    argv = ["--eval-frames", "4", "--iterations", "1", "2", "--optimise-steps", "6", "--every", "3"]
    run_gap(monkeypatch, str(state), *argv, "--out", str(out))  # 2 is the state's own: once
    rows = json.loads(out.read_text())
    assert [r["latents"] for r in rows] == [
        "refined, I = 2",
        "refined, I = 1",
        "optimised, 3 steps",
        "optimised, 6 steps",
    ]
    assert all(r["step"] == 4 and 0 <= r["background_weight_plain"] <= 1 for r in rows)
    assert rows[3]["loss"] < rows[0]["loss"]


def test_bad_states_and_arguments_are_refused_naming_them(monkeypatch, tmp_path, state):
    with pytest.raises(SystemExit, match="no such state file"):
        run_gap(monkeypatch, str(tmp_path / "missing.pt"))
    with pytest.raises(SystemExit, match="--iterations"):
        run_gap(monkeypatch, str(state), "--iterations", "0")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(1)}, foreign)
    with pytest.raises(SystemExit, match="foreign.pt: not a discovery-probe state"):
        run_gap(monkeypatch, str(foreign))
    saved = torch.load(state, weights_only=True)
    for name, value, message in (
        ("mixture", "bogus", "do not parse"),
        ("colour", "red", "'colour' is not one of the probe's"),
        ("keep_optimiser", "yes", "not True/False"),
    ):
        bad = tmp_path / f"bad-{name}.pt"
        torch.save({**saved, "args": {**saved["args"], name: value}}, bad)
        with pytest.raises(SystemExit, match=f"bad-{name}.pt: .*{message}"):
            inference_gap.saved_arguments(bad, torch.load(bad, weights_only=True))
    wrong = tmp_path / "wrong.pt"
    torch.save({**saved, "args": {**saved["args"], "latent_dim": "5"}}, wrong)
    with pytest.raises(SystemExit, match="wrong.pt: its model does not fit"):
        run_gap(monkeypatch, str(wrong), "--eval-frames", "2")

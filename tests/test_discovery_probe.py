"""scripts/discovery_probe.py: trains discovery on frames of a towel_pick file with masks, logs
fg-ARI / mask entropy / NLL / KL and a slot figure per evaluation as one MLflow run, and refuses a
file without ground-truth masks naming it."""

import sys
from pathlib import Path

import mlflow
import numpy as np
import pytest
import torch

from datamodules.formats.towel_pick_h5 import write_towel_pick
from lightning_modules.object_centric_ssm import ObjectCentricSSM

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import discovery_probe  # noqa: E402


@pytest.fixture(autouse=True)
def restore_tracking_uri():
    """The probe sets MLflow's process-wide tracking URI; later tests get theirs back."""
    previous = mlflow.get_tracking_uri()
    yield
    mlflow.set_tracking_uri(previous)


def video(path: Path, masks: bool, label: int = 1) -> Path:
    """A tiny generated-video file: a red square on grey at random places, labelled ``label``."""
    rng = np.random.default_rng(0)
    splits = {}
    for split, episodes in (("train", 3), ("test", 2)):
        imgs = np.full((4, episodes, 16, 16, 3), 200, dtype=np.uint8)
        labels = np.zeros((4, episodes, 16, 16), dtype=np.uint8)
        for t in range(4):
            for e in range(episodes):
                y, x = rng.integers(0, 10, 2)
                imgs[t, e, y : y + 5, x : x + 5] = (255, 0, 0)
                labels[t, e, y : y + 5, x : x + 5] = label
        splits[split] = {"imgs": imgs, "actions": np.zeros((4, episodes, 4), np.float32)}
        if masks:
            splits[split]["masks"] = labels
    write_towel_pick(path, splits)
    return path


def run_probe(monkeypatch, tmp_path, file: Path, *extra: str) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    argv = ["discovery_probe.py", "--video", str(file), "--steps", "4", "--eval-every", "2"]
    argv += ["--batch", "2", "--slots", "3", "--latent-dim", "4", "--eval-frames", "6"]
    argv += ["--hidden", "8", "--decoder-channels", "4", "--refinement-channels", "4", *extra]
    monkeypatch.setattr(sys, "argv", argv)
    discovery_probe.main()


def probe_model() -> ObjectCentricSSM:
    """The model ``run_probe``'s arguments build (the probe's default first layer is tiled)."""
    return ObjectCentricSSM(
        slots=3,
        latent_dim=4,
        image_size=16,
        hidden=8,
        decoder_channels=4,
        refinement_channels=4,
        decoder_first_layer="tiled",
    )


def test_probe_logs_segmentation_metrics_and_figures(monkeypatch, tmp_path):
    figure = tmp_path / "slots.png"
    run_probe(monkeypatch, tmp_path, video(tmp_path / "v.h5", masks=True), "--figure", str(figure))
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["ocssm-discovery-probe"], output_format="list")
    assert run.info.status == "FINISHED"
    history = client.get_metric_history(run.info.run_id, "fg_ari")
    assert [m.step for m in history] == [2, 4]
    assert all(-1.0 <= m.value <= 1.0 for m in history)
    entropy = client.get_metric_history(run.info.run_id, "mask_entropy")[-1].value
    assert 0.0 <= entropy <= np.log(3) + 1e-6
    # sigma_O starts at the authors' 1.14598 (raw 1); four Adam steps at 3e-4 move raw by <= 1.2e-3
    sigma_o = client.get_metric_history(run.info.run_id, "sigma_o")[-1].value
    assert sigma_o == pytest.approx(1.14598, abs=1e-3) and sigma_o != pytest.approx(1.14598, 1e-7)
    assert client.get_metric_history(run.info.run_id, "posterior_std")[-1].value > 0.0
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert artifacts == {"slots_step000002.png", "slots_step000004.png"}
    # beside the store, not under ./mlruns of the folder the probe ran in
    beside = (tmp_path / "mlruns" / "artifacts" / "ocssm-discovery-probe").as_uri()
    assert client.get_experiment(run.info.experiment_id).artifact_location == beside
    assert (tmp_path / "mlruns" / "artifacts" / "ocssm-discovery-probe" / run.info.run_id).is_dir()
    assert figure.stat().st_size > 0
    assert run.data.params["slots"] == "3"


def test_probe_refuses_a_file_without_masks(monkeypatch, tmp_path):
    file = video(tmp_path / "nomasks.h5", masks=False)
    with pytest.raises(SystemExit, match="nomasks.h5.*masks"):
        run_probe(monkeypatch, tmp_path, file)


def test_a_resumed_probe_ends_where_an_unbroken_one_does(monkeypatch, tmp_path):
    file = video(tmp_path / "v.h5", masks=True)
    whole, broken = tmp_path / "whole.pt", tmp_path / "broken.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(whole))
    run_probe(monkeypatch, tmp_path, file, "--resume", str(broken), "--steps", "2")
    assert torch.load(broken, weights_only=True)["step"] == 2
    run_probe(monkeypatch, tmp_path, file, "--resume", str(broken), "--steps", "4")
    a, b = torch.load(whole, weights_only=True), torch.load(broken, weights_only=True)
    assert a["step"] == b["step"] == 4
    assert a["model"].keys() == b["model"].keys()
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    # the resumed probe went on in its own MLflow run: one run, evaluations at 2 and 4
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    history = client.get_metric_history(b["run_id"], "fg_ari")
    assert [m.step for m in history] == [2, 4]
    assert [m.value for m in history] == [
        m.value for m in client.get_metric_history(a["run_id"], "fg_ari")
    ]
    assert len(mlflow.search_runs(experiment_names=["ocssm-discovery-probe"])) == 2
    assert not (tmp_path / "broken.pt.partial").exists()
    assert not list(tmp_path.glob(".broken.pt.*"))  # no temporary file left beside the state


def test_a_time_budget_stops_training_evaluates_and_saves_at_that_step(monkeypatch, tmp_path):
    file = video(tmp_path / "v.h5", masks=True)
    whole, state = tmp_path / "whole.pt", tmp_path / "state.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(whole))  # no budget: to step 4
    # a budget that has passed after the first step: evaluated and saved at step 1, not 2 or 4
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--minutes", "1e-9")
    saved = torch.load(state, weights_only=True)
    assert saved["step"] == 1
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    assert [m.step for m in client.get_metric_history(saved["run_id"], "fg_ari")] == [1]
    # a larger budget goes on to --steps in the same run, as the unbroken run did: the
    # budget's own evaluation at step 1 took nothing from the random stream
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--minutes", "60")
    resumed, unbroken = torch.load(state, weights_only=True), torch.load(whole, weights_only=True)
    assert resumed["step"] == 4
    assert [m.step for m in client.get_metric_history(saved["run_id"], "fg_ari")] == [1, 2, 4]
    for name, tensor in unbroken["model"].items():
        assert torch.equal(tensor, resumed["model"][name]), name
    # the budget counts the saved clock (copies of the state at step 1): spent already, nothing
    # is trained; a ten-thousandth of a second left, one step
    for seconds, steps in ((1e6, 1), (3600 - 1e-4, 2)):
        clocked = tmp_path / f"clocked-{seconds}.pt"
        torch.save({**saved, "seconds": seconds}, clocked)
        run_probe(monkeypatch, tmp_path, file, "--resume", str(clocked), "--minutes", "60")
        assert torch.load(clocked, weights_only=True)["step"] == steps
    for bad in ("0", "-5", "nan"):
        with pytest.raises(SystemExit, match=f"--minutes {bad}: a time budget, > 0"):
            run_probe(monkeypatch, tmp_path, file, "--minutes", bad)


def test_resume_refuses_other_arguments_and_foreign_files(monkeypatch, tmp_path):
    file = video(tmp_path / "v.h5", masks=True)
    state = tmp_path / "state.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--steps", "2")
    with pytest.raises(SystemExit, match=r"state.pt.*other arguments.*--lr 0.0003"):
        run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--lr", "0.001")
    junk = tmp_path / "junk.pt"
    torch.save({"model": {}}, junk)
    with pytest.raises(SystemExit, match=r"junk.pt: not a discovery-probe state \(no step"):
        run_probe(monkeypatch, tmp_path, file, "--resume", str(junk))


def test_evaluate_only_scores_a_saved_state_without_training_it(monkeypatch, tmp_path):
    file = video(tmp_path / "v.h5", masks=True)
    state = tmp_path / "state.pt"
    with pytest.raises(SystemExit, match="--evaluate-only needs --resume"):
        run_probe(monkeypatch, tmp_path, file, "--evaluate-only")
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--steps", "2")
    before = torch.load(state, weights_only=True)
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--evaluate-only")
    after = torch.load(state, weights_only=True)
    assert after["step"] == 2
    for name, tensor in before["model"].items():
        assert torch.equal(tensor, after["model"][name]), name
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    # one more evaluation, at the saved step, in the probe's own run
    for name in (
        "fg_ari",
        "fg_ari_mean",
        "object_iou",
        "objects_found",
        "objects_in_background",
        "background_weight_plain",
    ):
        history = client.get_metric_history(before["run_id"], name)
        assert [m.step for m in history] == [2, 2], name
        assert all(0.0 <= m.value <= 1.0 for m in history if "ari" not in name), name
    # the test frames have no pusher: its IoU is not a number, not a made-up 0
    assert np.isnan(client.get_metric_history(before["run_id"], "pusher_iou")[-1].value)
    assert len(mlflow.search_runs(experiment_names=["ocssm-discovery-probe"])) == 1
    # where the NLL is paid, under both mixtures whichever one the probe trained with
    for name in ("nll_background_channel", "nll_objects_pixel", "nll_background_plain_pixel"):
        assert len(client.get_metric_history(before["run_id"], name)) == 2, name


def test_nll_by_kind_against_hand_computation():
    """Two pixels of a 1 x 2 frame: background (label 0) drawn by slot 0 exactly, and an object
    (label 1) that slot 0 gets right in red only and slot 1 in green and blue only (the
    "palette"): per channel the object pixel is cheap, per pixel it is not."""
    from lightning_modules.objectives.image_likelihood import slot_log_sigmas

    sigma = 0.1
    frame = torch.tensor([[0.5, 0.9], [0.5, 0.1], [0.5, 0.1]]).view(1, 3, 1, 2)
    rgb = torch.tensor(
        [[[0.5, 0.9], [0.5, 0.5], [0.5, 0.5]], [[0.5, 0.5], [0.5, 0.1], [0.5, 0.1]]]
    ).view(1, 2, 3, 1, 2)
    mask_logprobs = torch.full((1, 2, 1, 1, 2), 0.5).log()
    labels = torch.tensor([[[0, 1]]])

    def normal(x, m):  # without the 0.5 log(2 pi) constant, as the likelihood
        return np.exp(-np.log(sigma) - 0.5 * (x - m) ** 2 / sigma**2)

    object_channel = -sum(
        np.log(0.5 * normal(x, a) + 0.5 * normal(x, b))
        for x, a, b in zip((0.9, 0.1, 0.1), (0.9, 0.5, 0.5), (0.5, 0.1, 0.1))
    )
    object_pixel = -np.log(
        0.5 * np.prod([normal(x, a) for x, a in zip((0.9, 0.1, 0.1), (0.9, 0.5, 0.5))])
        + 0.5 * np.prod([normal(x, b) for x, b in zip((0.9, 0.1, 0.1), (0.5, 0.1, 0.1))])
    )
    background_channel = -3 * np.log(normal(0.5, 0.5))  # both slots draw it exactly
    background_pixel = -np.log(normal(0.5, 0.5) ** 3)
    scores = discovery_probe.nll_by_kind(
        labels, frame, rgb, mask_logprobs, slot_log_sigmas(2, sigma, sigma)
    )
    assert scores["nll_objects_channel"] == pytest.approx(object_channel, rel=1e-5)
    assert scores["nll_objects_pixel"] == pytest.approx(object_pixel, rel=1e-5)
    assert scores["nll_background_channel"] == pytest.approx(background_channel, rel=1e-5)
    assert scores["nll_background_pixel"] == pytest.approx(background_pixel, rel=1e-5)
    assert scores["nll_objects_pixel"] - scores["nll_objects_channel"] > 6
    # the background pixel touches the object: it is the edge, and no plain table is left
    assert scores["nll_background_edge_pixel"] == pytest.approx(background_pixel, rel=1e-5)
    assert np.isnan(scores["nll_background_plain_pixel"])
    assert np.isnan(scores["nll_pusher_pixel"])  # no pusher in the frame


def test_a_state_written_before_an_argument_existed_resumes_at_its_old_value(monkeypatch, tmp_path):
    file = video(tmp_path / "v.h5", masks=True)
    state = tmp_path / "state.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--steps", "2")
    saved = torch.load(state, weights_only=True)
    for name in ("mixture", "decoder_lr", "slot_sigma_first", "slot_sigma_rest"):
        del saved["args"][name]  # as written before these options were added
    torch.save(saved, state)
    run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--steps", "4")
    assert torch.load(state, weights_only=True)["step"] == 4
    with pytest.raises(SystemExit, match=r"other arguments.*--mixture channel"):
        run_probe(monkeypatch, tmp_path, file, "--resume", str(state), "--mixture", "pixel")


def test_decoder_lr_puts_the_decoder_in_a_group_of_its_own(monkeypatch, tmp_path):
    model = ObjectCentricSSM(slots=2, latent_dim=4, image_size=16, decoder_channels=4)
    assert discovery_probe.parameter_groups(model, None) == list(model.parameters())
    rest, decoder = discovery_probe.parameter_groups(model, 1e-4)
    assert decoder["lr"] == 1e-4 and "lr" not in rest
    assert {id(p) for p in decoder["params"]} == {id(p) for p in model.decoder.parameters()}
    every = [id(p) for p in rest["params"] + decoder["params"]]
    assert sorted(every) == sorted(id(p) for p in model.parameters())  # each exactly once
    with pytest.raises(SystemExit, match="--decoder-lr 0.0: a learning rate"):
        discovery_probe.parameter_groups(model, 0.0)
    file, state = video(tmp_path / "v.h5", masks=True), tmp_path / "state.pt"
    run_probe(monkeypatch, tmp_path, file, "--decoder-lr", "1e-5", "--resume", str(state))
    groups = torch.load(state, weights_only=True)["optimiser"]["param_groups"]
    assert [g["lr"] for g in groups] == [3e-4, 1e-5]  # --lr's default, then the decoder's


def test_model_from_trains_another_probes_model_on_in_a_new_run(monkeypatch, tmp_path):
    file, saved, new = video(tmp_path / "v.h5", masks=True), tmp_path / "a.pt", tmp_path / "b.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(saved), "--steps", "2")
    run_probe(
        monkeypatch,
        tmp_path,
        file,
        *("--model-from", str(saved), "--freeze-decoder", "--resume", str(new)),
    )
    before, after = torch.load(saved, weights_only=True), torch.load(new, weights_only=True)
    assert after["step"] == 4 and after["run_id"] != before["run_id"]
    decoder = [k for k in before["model"] if k.startswith("decoder.")]
    rest = [k for k in before["model"] if not k.startswith("decoder.") and "geco" not in k]
    assert decoder and rest
    # the decoder is the saved one, held; the refinement network trained on from its saved state
    assert all(torch.equal(before["model"][k], after["model"][k]) for k in decoder)
    assert not all(torch.equal(before["model"][k], after["model"][k]) for k in rest)
    # and it is not a fresh one: two steps of Adam moved every decoder tensor from its init
    torch.manual_seed(0)
    initial = probe_model().state_dict()
    assert initial.keys() == after["model"].keys()
    assert not any(torch.equal(initial[k], after["model"][k]) for k in decoder if "weight" in k)
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    # the new run's curve starts at the loaded model (step 2), then its own evaluation at 4
    assert [m.step for m in client.get_metric_history(after["run_id"], "fg_ari")] == [2, 4]
    assert client.get_run(after["run_id"]).data.params["model_from"] == str(saved)
    # the new run resumes like any other, with --model-from as one of its arguments
    with pytest.raises(SystemExit, match=r"other arguments.*--model-from"):
        run_probe(monkeypatch, tmp_path, file, "--resume", str(new))
    # from its own state alone: the file it started from is not read again
    saved.rename(tmp_path / "moved.pt")
    args = ("--model-from", str(saved), "--freeze-decoder", "--resume", str(new), "--steps", "6")
    run_probe(monkeypatch, tmp_path, file, *args)
    resumed = torch.load(new, weights_only=True)
    assert resumed["step"] == 6 and resumed["run_id"] == after["run_id"]
    assert all(torch.equal(before["model"][k], resumed["model"][k]) for k in decoder)


def test_model_from_refuses_another_shape_a_second_decoder_and_a_missing_file(
    monkeypatch, tmp_path
):
    file, saved = video(tmp_path / "v.h5", masks=True), tmp_path / "a.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(saved), "--steps", "2")
    with pytest.raises(SystemExit, match=r"a.pt: a model of another shape \(--latent-dim 4\)"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(saved), "--latent-dim", "5")
    with pytest.raises(SystemExit, match="--model-from holds a decoder already"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(saved), "--decoder-from", "x")
    with pytest.raises(SystemExit, match=r"--model-from .*gone.pt: no such file"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(tmp_path / "gone.pt"))
    junk = tmp_path / "junk.pt"
    torch.save({"weights": {}}, junk)
    with pytest.raises(SystemExit, match=r"junk.pt: not a discovery-probe state \(no step"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(junk))


def test_model_from_widens_a_narrower_decoder_and_refuses_a_narrowing(monkeypatch, tmp_path):
    file, saved, new = video(tmp_path / "v.h5", masks=True), tmp_path / "a.pt", tmp_path / "b.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(saved), "--steps", "2")
    wide_args = ("--model-from", str(saved), "--decoder-kernel", "5", "--freeze-decoder")
    run_probe(monkeypatch, tmp_path, file, *wide_args, "--resume", str(new))
    before, after = torch.load(saved, weights_only=True), torch.load(new, weights_only=True)
    assert after["args"]["decoder_kernel"] == "5" and after["step"] == 4
    weight = "decoder.net.1.weight"
    assert before["model"][weight].shape[-1] == 3 and after["model"][weight].shape[-1] == 5
    # the saved taps sit at the centre of the frozen 5 x 5 kernel, zeros around them
    torch.testing.assert_close(after["model"][weight][..., 1:-1, 1:-1], before["model"][weight])
    assert after["model"][weight][..., 0, :].abs().sum() == 0
    narrowed = tmp_path / "c.pt"
    with pytest.raises(SystemExit, match=r"b.pt: a model of another shape \(--decoder-kernel 5\)"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(new), "--resume", str(narrowed))


def test_slot_sigmas_reach_the_model_and_bad_ones_are_refused():
    parse = discovery_probe.probe_parser().parse_args
    base = ["--video", "v.h5", "--slots", "3", "--latent-dim", "4", "--hidden", "8"]
    equal = discovery_probe.build_model(parse([*base, "--slot-sigma-first", "0.11"]), 16)
    assert equal.log_sigmas.exp().tolist() == pytest.approx([0.11, 0.11, 0.11])
    default = discovery_probe.build_model(parse(base), 16)
    assert default.log_sigmas.exp().tolist() == pytest.approx([0.09, 0.11, 0.11])
    with pytest.raises(SystemExit, match="--slot-sigma-rest -0.1: standard deviations"):
        discovery_probe.build_model(parse([*base, "--slot-sigma-rest", "-0.1"]), 16)


def test_kl_warmup_becomes_the_models_schedule_and_bad_values_are_refused():
    assert discovery_probe.kl_schedule(0, 0.0) == [[0, 1.0]]
    assert discovery_probe.kl_schedule(2000, 0.1) == [[0, 0.1], [2000, 1.0]]
    with pytest.raises(SystemExit, match="--kl-warmup -1: a number of steps"):
        discovery_probe.kl_schedule(-1, 0.0)
    with pytest.raises(SystemExit, match="--kl-warmup-weight -0.5: a weight"):
        discovery_probe.kl_schedule(10, -0.5)


def test_keep_optimiser_carries_adams_moments_at_the_new_rate(monkeypatch, tmp_path):
    file, saved, new = video(tmp_path / "v.h5", masks=True), tmp_path / "a.pt", tmp_path / "b.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(saved), "--steps", "2")
    moments = torch.load(saved, weights_only=True)["optimiser"]["state"]
    kept = discovery_probe.argparse.Namespace(decoder_kernel=3, decoder_lr=None)
    model = probe_model()
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-5)
    state = torch.load(saved, weights_only=True)
    discovery_probe.load_optimiser_from(saved, state, optimiser, kept)
    assert optimiser.param_groups[0]["lr"] == 1e-5  # this run's rate, not the saved 3e-4
    assert optimiser.state_dict()["state"][0]["step"] == moments[0]["step"] == 2
    torch.testing.assert_close(optimiser.state_dict()["state"][0]["exp_avg"], moments[0]["exp_avg"])
    # through the probe: the new run's Adam counts on from the saved run's two steps
    args = ("--model-from", str(saved), "--keep-optimiser", "--lr", "1e-5", "--resume", str(new))
    run_probe(monkeypatch, tmp_path, file, *args)
    after = torch.load(new, weights_only=True)["optimiser"]
    assert after["param_groups"][0]["lr"] == 1e-5 and after["state"][0]["step"] == 4
    with pytest.raises(SystemExit, match=r"a.pt: --keep-optimiser .*\(--decoder-lr None there"):
        run_probe(monkeypatch, tmp_path, file, *args[:3], "--decoder-lr", "1e-4")
    with pytest.raises(SystemExit, match=r"--keep-optimiser .*\(--decoder-kernel 3 there, 5 here"):
        run_probe(monkeypatch, tmp_path, file, *args[:3], "--decoder-kernel", "5")
    with pytest.raises(SystemExit, match="--keep-optimiser needs --model-from"):
        run_probe(monkeypatch, tmp_path, file, "--keep-optimiser")


def test_model_from_refuses_a_kernel_size_that_is_not_a_number(monkeypatch, tmp_path):
    file, saved = video(tmp_path / "v.h5", masks=True), tmp_path / "a.pt"
    run_probe(monkeypatch, tmp_path, file, "--resume", str(saved), "--steps", "2")
    state = torch.load(saved, weights_only=True)
    state["args"]["decoder_kernel"] = "five"
    torch.save(state, saved)
    with pytest.raises(SystemExit, match=r"a.pt: its decoder_kernel 'five' is not a kernel size"):
        run_probe(monkeypatch, tmp_path, file, "--model-from", str(saved), "--decoder-kernel", "5")


def test_step_benchmark_times_the_probes_own_step_and_refuses_bad_counts(capsys):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import discovery_step

    args = discovery_step.benchmark_parser().parse_args(
        ["--slots", "2", "--iterations", "2", "--batch", "2", "--warmup", "0", "--repeats", "2"]
    )
    threads = torch.get_num_threads()
    try:
        row = discovery_step.step_seconds(args, 1)
    finally:
        torch.set_num_threads(threads)
    assert row["threads"] == 1 and row["steps"] == 2 and row["median_s"] > 0
    with pytest.raises(SystemExit, match="--threads"):
        discovery_step.main(["--threads", "0"])
    with pytest.raises(SystemExit, match="--repeats 0"):
        discovery_step.main(["--repeats", "0"])


def test_mean_decoded_ari_scores_the_masks_of_the_refined_posteriors_means(monkeypatch):
    model, k, d = probe_model(), 3, 4
    labels = torch.zeros(1, 16, 16, dtype=torch.int64)
    labels[:, :, :8], labels[:, :, 8:] = 1, 2  # two segments, no background
    split = torch.full((1, k, 1, 16, 16), -30.0)
    split[:, 0, :, :, :8], split[:, 1, :, :, 8:] = 0.0, 0.0  # one slot a segment
    merged = torch.full((1, k, 1, 16, 16), -30.0)
    merged[:, 0] = 0.0  # one slot for both
    lam = torch.cat([torch.full((1, k, d), 0.5), torch.zeros(1, k, d)], dim=-1)
    sampled = {
        "lam": lam,
        "rgb": torch.rand(1, k, 3, 16, 16),
        "mask_logprobs": merged,
        "nll": torch.zeros(1),
        "kl": torch.zeros(1),
    }
    monkeypatch.setattr(discovery_probe, "discover", lambda *a: sampled)
    decoded = []

    def decode(z):
        decoded.append(z)
        return sampled["rgb"], split

    monkeypatch.setattr(model, "decode", decode)
    metrics = discovery_probe.evaluate(model, torch.rand(1, 3, 16, 16), labels, 2, 10, 32)
    assert torch.equal(decoded[0], torch.full((1, k, d), 0.5))  # the means, not the std half
    assert metrics["fg_ari"] == pytest.approx(0.0)  # the sample's masks merge the segments
    assert metrics["fg_ari_mean"] == pytest.approx(1.0)  # the means' masks split them

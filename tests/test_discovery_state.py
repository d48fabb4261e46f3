"""``model.discovery_from``: a world model starts from a discovery trained alone (the probe's
state or a checkpoint), its dynamics and GECO afresh; a file that does not fit is refused first."""

import pytest
import torch
from conftest import SMALL_SSM, run_here
from test_checkpoint_safety import crafted_checkpoint
from test_ocssm_cli import model_configs, tiny_config

from lightning_modules.checkpoint_file import UnsafeCheckpointError, read_checkpoint
from lightning_modules.object_centric_ssm import ObjectCentricSSM

DISCOVERY = ("decoder.", "refinement.", "initial_mean", "discovery_raw_variance")


def trained(seed: int) -> ObjectCentricSSM:
    """A model whose every weight differs from a fresh one's (as after training)."""
    torch.manual_seed(seed)
    model = ObjectCentricSSM(**SMALL_SSM)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn_like(p))
        model.geco.zeta.fill_(2.5)
    return model


@pytest.mark.parametrize(
    "layout, step, origin",
    [
        ("model", "step", "a discovery probe's state after step 24748"),
        ("state_dict", "global_step", "a checkpoint after step 24748"),
    ],
)
def test_the_discovery_part_is_copied_and_the_dynamics_and_geco_are_left(
    tmp_path, caplog, layout, step, origin
):
    source = trained(1)
    path = tmp_path / "discovery.pt"
    torch.save({layout: source.state_dict(), step: 24748}, path)
    torch.manual_seed(2)
    model = ObjectCentricSSM(**SMALL_SSM)
    fresh = {k: v.clone() for k, v in model.state_dict().items()}
    model.hparams.discovery_from = str(path)
    with caplog.at_level("INFO"):
        model.load_pretrained()
    assert f"discovery.pt: decoder, refinement network and lambda_0 loaded from {origin}" in (
        caplog.text
    )
    saved, now = source.state_dict(), model.state_dict()
    copied = [k for k in now if k.startswith(DISCOVERY)]
    assert {k.split(".")[0] for k in copied} == {
        "decoder",
        "refinement",
        "initial_mean",
        "discovery_raw_variance",
    }
    assert all(torch.equal(now[k], saved[k]) for k in copied)
    left = [k for k in now if not k.startswith(DISCOVERY)]
    assert any(k.startswith("dynamics.") for k in left) and "geco.zeta" in left
    assert all(torch.equal(now[k], fresh[k]) for k in left)
    assert not any(torch.equal(now[k], saved[k]) for k in left if k.startswith("dynamics."))
    # loaded once per fit: a second call (setup after the CLI's) does not read the file again
    path.unlink()
    model.load_pretrained()


def test_a_discovery_of_another_shape_is_refused_naming_the_weights_and_the_options(tmp_path):
    path = tmp_path / "wide.pt"
    torch.save(
        {"model": ObjectCentricSSM(**{**SMALL_SSM, "decoder_channels": 16}).state_dict()}, path
    )
    model = ObjectCentricSSM(**SMALL_SSM, discovery_from=str(path))
    with pytest.raises(
        ValueError,
        match=r"model.init_args.discovery_from=.*wide.pt: its discovery does not fit this model "
        r"\(decoder.latent_part.weight: \(16, 8\) there, \(8, 8\) here.*decoder_channels",
    ):
        model.load_pretrained()
    # the slots share their weights: a discovery trained with another K fits
    torch.save({"model": ObjectCentricSSM(**{**SMALL_SSM, "slots": 5}).state_dict()}, path)
    ObjectCentricSSM(**SMALL_SSM, discovery_from=str(path)).load_pretrained()


def test_files_without_a_usable_discovery_are_refused_naming_the_file(tmp_path):
    def refused(content, match):
        path = tmp_path / "bad.pt"
        torch.save(content, path)
        with pytest.raises(ValueError, match=rf"discovery_from={path}: {match}"):
            ObjectCentricSSM(**SMALL_SSM, discovery_from=str(path)).load_pretrained()

    refused({"weights": {}}, "neither a discovery probe's state")
    refused([1, 2], "neither a discovery probe's state")
    refused({"model": {"dynamics.x": torch.zeros(2)}}, "no discovery weights in it")
    diverged = trained(3).state_dict()
    diverged["decoder.latent_part.weight"][0, 0] = float("nan")
    refused({"model": diverged}, "non-finite values in decoder.latent_part.weight")
    with pytest.raises(FileNotFoundError, match=r"discovery_from=.*missing.pt: no such"):
        ObjectCentricSSM(**SMALL_SSM, discovery_from=str(tmp_path / "missing.pt")).load_pretrained()


def test_a_crafted_file_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    path = crafted_checkpoint(tmp_path, marker)
    with pytest.raises(UnsafeCheckpointError, match=r"discovery_from=.*refused to load"):
        ObjectCentricSSM(**SMALL_SSM, discovery_from=str(path)).load_pretrained()
    assert not marker.exists()


def test_the_cli_refuses_a_discovery_that_does_not_fit_before_any_data(workdir):
    from intentlab.cli import IntentlabCLI

    path = workdir / "other.pt"
    torch.save({"model": ObjectCentricSSM(**{**SMALL_SSM, "latent_dim": 4}).state_dict()}, path)
    tiny = tiny_config(workdir, {"slots": 3, "hidden": 16, "discovery_from": str(path)})
    with pytest.raises(ValueError, match=r"discovery_from=.*other.pt: its discovery does not fit"):
        IntentlabCLI(args=["fit", *model_configs("ours"), "--config", str(tiny)])
    assert not (workdir / "data").exists()  # refused before generating anything


def test_a_resumed_fit_does_not_read_the_file(tmp_path, caplog):
    missing = tmp_path / "moved.pt"
    model = ObjectCentricSSM(**SMALL_SSM, discovery_from=str(missing))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with caplog.at_level("INFO"):
        model.load_pretrained(resuming=True)  # the CLI, with --ckpt_path
    assert "moved.pt: not read, the fit resumes from its checkpoint" in caplog.text
    model.load_pretrained()  # setup("fit") afterwards: done already, so the file is not opened
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
    with pytest.raises(FileNotFoundError, match="moved.pt: no such"):
        ObjectCentricSSM(**SMALL_SSM, discovery_from=str(missing)).load_pretrained()


@pytest.mark.slow
def test_a_fit_resumes_after_its_discovery_file_was_moved(workdir, caplog):
    from intentlab.cli import IntentlabCLI

    path = workdir / "discovery.pt"
    tiny = tiny_config(workdir, {"slots": 3, "hidden": 16, "discovery_from": str(path)})
    configs = [*model_configs("ours"), "--config", str(tiny)]
    own = IntentlabCLI(args=configs, run=False).model  # a discovery of the model's own shapes
    torch.save({"model": own.state_dict(), "step": 9}, path)
    args = ["fit", *configs, "--test_after_fit", "false"]
    args += ["--trainer.max_epochs", "10"]
    run_here([*args, "--trainer.max_steps", "2"], workdir)
    path.rename(workdir / "elsewhere.pt")
    with caplog.at_level("INFO"):
        run_here([*args, "--trainer.max_steps", "3", "--ckpt_path", "last"], workdir)
    assert "discovery.pt: not read, the fit resumes from its checkpoint" in caplog.text
    last = read_checkpoint(next(workdir.glob("checkpoints/**/last.ckpt")))
    assert last["global_step"] == 3

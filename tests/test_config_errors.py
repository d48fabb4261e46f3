"""Bad configs fail at parse or construction time, before any data or training, naming the field."""

import pytest
from conftest import GOAL, TINY_GOAL, goal_configs

from intentlab.cli import IntentlabCLI


def parse_error(capsys, args):
    with pytest.raises(SystemExit) as exc:
        IntentlabCLI(args=["fit", *goal_configs("ids"), *TINY_GOAL, *args])
    assert exc.value.code != 0
    return capsys.readouterr().err


def test_unknown_key_is_rejected_with_its_name(workdir, capsys):
    err = parse_error(capsys, ["--model.init_args.num_sampels", "3"])
    assert "num_sampels" in err


def test_alpha_above_one_is_rejected_naming_alpha(workdir, capsys):
    err = parse_error(capsys, ["--model.init_args.alpha", "1.5"])
    assert "alpha" in err


def test_zero_samples_is_rejected_naming_num_samples(workdir, capsys):
    err = parse_error(capsys, ["--model.init_args.num_samples", "0"])
    assert "num_samples" in err


def test_alpha_below_one_over_n_fails_before_training(workdir):
    with pytest.raises(ValueError, match=r"model.alpha=0.1 is below 1/N"):
        IntentlabCLI(
            args=["fit", *goal_configs("ids"), *TINY_GOAL, "--model.init_args.alpha", "0.1"]
        )
    assert not (workdir / "data").exists()  # nothing was generated


def test_mismatched_action_dim_names_the_field(workdir):
    with pytest.raises(ValueError, match=r"model.init_args.action_dim=3"):
        IntentlabCLI(
            args=[
                "fit",
                *goal_configs("ids"),
                *TINY_GOAL,
                "--model.init_args.action_dim",
                "3",
                "--trainer.max_epochs",
                "1",
            ]
        )


@pytest.mark.parametrize("content", [b"not a checkpoint", b""])
def test_unreadable_checkpoint_fails_before_training_naming_ckpt_path(workdir, content):
    bad = workdir / "broken.ckpt"
    bad.write_bytes(content)
    with pytest.raises(ValueError, match=r"ckpt_path=.*broken.ckpt is not a readable checkpoint"):
        IntentlabCLI(args=["fit", *goal_configs("ids"), *TINY_GOAL, "--ckpt_path", str(bad)])
    assert not (workdir / "data").exists()


def test_a_yaml_syntax_error_names_the_file_line_and_column(workdir, capsys):
    broken = workdir / "broken.yaml"
    broken.write_text("model:\n  init_args:\n    alpha: [0.4\n")
    err = parse_error(capsys, ["--config", str(broken)])
    assert f"config file {broken}: not valid YAML at line 4, column 1" in err


def test_a_variant_config_without_its_base_says_which_file_and_that_the_base_goes_first(
    workdir, capsys
):
    with pytest.raises(SystemExit):
        IntentlabCLI(args=["fit", "--config", str(GOAL / "ids.yaml")])
    err = capsys.readouterr().err
    assert (
        f"config file {GOAL / 'ids.yaml'} sets model options (objective) but no model.class_path"
        in err
    )
    assert (
        f"which must come first (here: --config {GOAL / 'base.yaml'} --config {GOAL / 'ids.yaml'})"
        in err
    )


@pytest.mark.parametrize(
    "name, option",
    [
        ("goal", "--num_targets"),
        ("reach", "--num_configs"),
        ("traffic", "--recordings"),
        ("video", "--towel_pick_file"),
    ],
)
def test_intentlab_data_help_lists_the_options_with_their_descriptions(name, option, capsys):
    from intentlab.data import main as data_main

    with pytest.raises(SystemExit) as exc:
        data_main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"intentlab data {name}" in out and option in out and "(type:" in out


def test_the_model_options_named_on_a_command_line_are_found_in_every_spelling():
    from intentlab.cli import explicit_model_options

    line = [
        "test",
        "--config",
        "configs/maairl/base.yaml",
        "--model.init_args.eval_samples",
        "100",
        "--model.init_args.val_samples=5",
        "--model.hidden",
        "8",
        "--data.init_args.seed",
        "3",
        "--ckpt_path",
        "model.ckpt",
    ]
    assert explicit_model_options(line) == [
        "model.init_args.eval_samples",
        "model.init_args.val_samples",
        "model.init_args.hidden",
    ]

"""Every constructor argument of every LightningModule and DataModule has a description that
jsonargparse can read (Google-style ``Args:``, one argument per line), so ``--help`` shows it."""

import importlib
import inspect
import pkgutil

import lightning.pytorch as pl
import pytest
from docstring_parser import parse

import datamodules
import lightning_modules


def project_classes():
    found = []
    for package in (lightning_modules, datamodules):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            module = importlib.import_module(info.name)
            for obj in vars(module).values():
                if (
                    inspect.isclass(obj)
                    and obj.__module__ == module.__name__
                    and issubclass(obj, (pl.LightningModule, pl.LightningDataModule))
                ):
                    found.append(obj)
    return sorted(found, key=lambda c: c.__name__)


def documented(cls) -> dict[str, str]:
    out: dict[str, str] = {}
    for klass in cls.__mro__:  # a subclass's **shared arguments are its base's
        for doc in (klass.__doc__, klass.__init__.__doc__):
            for param in parse(doc or "").params:
                out.setdefault(param.arg_name, (param.description or "").strip())
    return out


def test_the_project_has_the_classes_this_test_checks():
    names = {c.__name__ for c in project_classes()}
    assert {
        "IntentionPolicy",
        "LatentMultiAgentAIRL",
        "ObjectCentricSSM",
        "ConditionalVRNN",
        "TrafficDataModule",
        "VideoDataModule",
        "ReachDataModule",
        "PredictTheGoalDataModule",
    } <= names


@pytest.mark.parametrize("cls", project_classes(), ids=lambda c: c.__name__)
def test_every_constructor_argument_has_a_description(cls):
    docs = documented(cls)
    parameters = [
        p
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
    ]
    missing = [p.name for p in parameters if not docs.get(p.name)]
    assert not missing, (
        f"{cls.__name__}: no description for {missing} (one 'name: text' line each under Args:)"
    )
    assert parse(cls.__doc__ or "").short_description, (
        f"{cls.__name__}: the docstring needs a summary line first"
    )


def test_help_shows_a_shared_arguments_description_on_the_subclass(capsys):
    from intentlab.cli import IntentlabCLI

    with pytest.raises(SystemExit):
        IntentlabCLI(
            args=["fit", "--model.help", "lightning_modules.object_centric_ssm.ObjectCentricSSM"]
        )
    out = " ".join(capsys.readouterr().out.split())
    assert "--model.geco_ema GECO_EMA GECO's moving-average factor" in out
    assert "--model.slots SLOTS K, slots per frame" in out

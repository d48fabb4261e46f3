"""Every shipped config and sweep file composes and instantiates (model, data, trainer; no data
generated, nothing trained), so a broken config fails here rather than at a user's first run."""

from dataclasses import replace

import pytest
from conftest import REPO

from intentlab.sweep import Sweep, resolve

pytestmark = pytest.mark.slow  # about a minute: every shipped configuration is built

CONFIGS = REPO / "configs"
SWEEPS = sorted((CONFIGS / "sweeps").glob("*.yaml"))
# the files each shipped file needs between its family's base and itself (variants of a model
# class come after the class's own file; overlays after a variant)
BEFORE = {
    "isnn/goal/paper_scale.yaml": ["isnn/goal/ids.yaml"],
    "maairl/stabilised.yaml": ["maairl/w_latent.yaml"],
    "maairl/highd_density.yaml": ["maairl/w_latent.yaml"],
    "maairl/oracle_latent.yaml": ["maairl/w_latent.yaml"],
    "maairl/oracle_manoeuvre.yaml": ["maairl/w_latent.yaml"],
    "maairl/aircraft.yaml": ["maairl/w_latent.yaml"],
    "ocssm/ours.yaml": ["ocssm/ssm.yaml"],
    "ocssm/op3.yaml": ["ocssm/ssm.yaml"],
    "ocssm/paper_scale.yaml": ["ocssm/ssm.yaml", "ocssm/ours.yaml"],
    "ocssm/ssm_paper_scale.yaml": ["ocssm/ssm.yaml", "ocssm/ours.yaml", "ocssm/paper_scale.yaml"],
    "ocssm/vrnn_paper_scale.yaml": ["ocssm/vrnn.yaml", "ocssm/paper_scale.yaml"],
}


def single_runs():
    """(name, config files) for every file of every family, on its family's base."""
    runs = []
    for base in sorted(CONFIGS.rglob("base.yaml")):
        for path in sorted(base.parent.glob("*.yaml")):
            rel = str(path.relative_to(CONFIGS))
            if path != base:
                runs.append((rel, [base, *(CONFIGS / f for f in BEFORE.get(rel, [])), path]))
    return runs


def test_every_config_file_is_covered():
    covered = {str(f.relative_to(CONFIGS)) for _, files in single_runs() for f in files}
    shipped = {
        str(p.relative_to(CONFIGS)) for p in CONFIGS.rglob("*.yaml") if "sweeps" not in p.parts
    }
    assert shipped == covered, shipped ^ covered


@pytest.mark.parametrize("name, files", single_runs(), ids=[name for name, _ in single_runs()])
def test_a_shipped_config_instantiates(name, files, workdir):
    sweep = Sweep(
        name="configs",
        base=[str(f) for f in files],
        variants={"run": {}},
        seeds=[0],
        metrics=["test/x"],
        overrides={"trainer.logger.init_args.experiment_name": "configs"},
    )
    children, errors = resolve(sweep)
    assert not errors, errors
    assert not (workdir / "data").exists()  # instantiating generates nothing


@pytest.mark.parametrize("path", SWEEPS, ids=[p.stem for p in SWEEPS])
def test_a_shipped_sweep_file_resolves_every_child(path, workdir, monkeypatch):
    monkeypatch.chdir(REPO)  # sweep files name configs relative to the repository
    sweep = Sweep.load(path)
    sweep = replace(sweep, seeds=sweep.seeds[:1])  # the other seeds only change seed_everything
    children, errors = resolve(sweep)
    assert not errors, errors
    assert all(len(c.config_hash) == 16 for c in children)

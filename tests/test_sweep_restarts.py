"""``restarts``: several seeds of a variant on each upstream checkpoint (e.g. 3 I-SNN seeds on
each of 2 NN trunks), named and tagged apart so the report counts each once."""

import pytest
import yaml
from conftest import GOAL

from intentlab.sweep import Sweep
from intentlab.sweep_runner import SweepRunner


def sweep_file(folder, restarts):
    spec = {
        "name": "restarts",
        "base": [str(GOAL / "base.yaml")],
        "variants": {
            "nn": {"configs": [str(GOAL / "nn.yaml")]},
            "ids": {
                "configs": [str(GOAL / "ids.yaml")],
                "checkpoints": {"model.init_args.init_trunk_from": "nn"},
                "restarts": restarts,
            },
        },
        "seeds": [0, 1],
        "metrics": ["test/coverage"],
    }
    path = folder / "restarts.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_restarts_share_their_seed_s_upstream_child_and_train_with_seed_plus_1000_r(tmp_path):
    children = Sweep.load(sweep_file(tmp_path, 3)).children()
    rows = [(c.name, c.seed_label, c.overrides["seed_everything"], c.needs) for c in children]
    upstream0 = {"model.init_args.init_trunk_from": "nn-seed0"}
    upstream1 = {"model.init_args.init_trunk_from": "nn-seed1"}
    assert rows == [
        ("nn-seed0", "0", 0, {}),
        ("ids-seed0", "0", 0, upstream0),
        ("ids-seed0r1", "0r1", 1000, upstream0),
        ("ids-seed0r2", "0r2", 2000, upstream0),
        ("nn-seed1", "1", 1, {}),
        ("ids-seed1", "1", 1, upstream1),
        ("ids-seed1r1", "1r1", 1001, upstream1),
        ("ids-seed1r2", "1r2", 2001, upstream1),
    ]
    runner = SweepRunner.__new__(SweepRunner)  # tags need only the sweep's name
    runner.sweep = Sweep.load(sweep_file(tmp_path, 3))
    tags = runner.child_tags(children[2])
    assert (tags["variant"], tags["seed"]) == ("ids", "0r1")


@pytest.mark.parametrize("bad", [0, -1, 1.5, "3", True])
def test_restarts_must_be_a_whole_number_of_at_least_one(tmp_path, bad):
    with pytest.raises(ValueError, match=r"variant 'ids' has restarts=.*whole number >= 1"):
        Sweep.load(sweep_file(tmp_path, bad))

"""The report table's cells: mean ± sample std over seeds, a lone seed's value without a spread."""

import math

from intentlab.report import Row, mean_std, table


def test_mean_std_is_the_sample_std_and_undefined_for_one_value():
    mean, std = mean_std([1.0, 2.0, 4.0])
    assert math.isclose(mean, 7 / 3) and math.isclose(
        std, math.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2)
    )
    mean, std = mean_std([0.5])
    assert mean == 0.5 and math.isnan(std)
    assert all(math.isnan(v) for v in mean_std([]))


def test_table_shows_a_single_seed_without_a_spread():
    rows = [
        Row("two", {"test/a": [0.25, 0.75]}, ["0", "1"], [10.0, 30.0]),
        Row("one", {"test/a": [0.5]}, ["0"], [12.0]),
        Row("none", {}, ["0"], []),
    ]
    md, cells = table(["test/a"], rows)
    header, two, one, none = cells
    assert header == ["variant", "test/a", "seeds", "wall time / run"]
    assert two == ["two", f"0.500 ± {math.sqrt(0.125):.3f}", "2 (0,1)", "20 s"]
    assert one == ["one", "0.500", "1 (0)", "12 s"]
    assert none == ["none", "n/a", "1 (0)", "n/a"]
    assert md.splitlines()[3] == "| one | 0.500 | 1 (0) | 12 s |"
    partial = Row("resumed", {"test/a": [0.5]}, ["0"], [12.0], wall_lower_bound=True)
    assert table(["test/a"], [partial])[1][1][-1] == ">= 12 s"  # a time known only in part


def test_bootstrap_interval_brackets_the_mean_and_is_repeatable():
    from intentlab.significance import bootstrap_interval

    assert bootstrap_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)
    low, high = bootstrap_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert 1.0 <= low < 3.0 < high <= 5.0 and (low, high) == bootstrap_interval(
        [1.0, 2.0, 3.0, 4.0, 5.0]
    )
    assert all(math.isnan(v) for v in bootstrap_interval([1.0]))


def test_welch_test_matches_a_hand_computed_case():
    from intentlab.significance import welch_test

    # means 2 and 5, variances 1 and 1, n = 3: t = -3 / sqrt(2 / 3) = -3.674, Welch df = 4 -> p = 0.0213
    difference, p = welch_test([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert difference == -3.0 and p == __import__("pytest").approx(0.02131, abs=2e-4)
    assert math.isnan(welch_test([1.0], [2.0, 3.0])[1])
    assert welch_test([1.0, 1.0], [1.0, 1.0])[1] == 1.0


def test_cells_from_three_seeds_carry_the_interval_and_the_comparison_names_the_reference():
    from intentlab.report import comparison

    rows = [
        Row("ref", {"test/a": [1.0, 2.0, 3.0]}, ["0", "1", "2"], []),
        Row("other", {"test/a": [4.0, 5.0, 6.0]}, ["0", "1", "2"], []),
    ]
    _, cells = table(["test/a"], rows)
    assert cells[1][1].startswith("2.000 ± 1.000 [") and cells[1][1].endswith("]")
    md, versus = comparison(["test/a"], rows, "ref")
    assert versus == [["vs ref", "test/a"], ["other", "+3.000 (p = 0.021)"]]
    with __import__("pytest").raises(ValueError, match="reference variant 'nope'"):
        comparison(["test/a"], rows, "nope")


def test_a_sweep_files_reference_must_be_one_of_its_variants(tmp_path):
    import pytest
    import yaml
    from conftest import GOAL

    from intentlab.sweep import Sweep

    spec = {
        "name": "s",
        "base": [str(GOAL / "base.yaml")],
        "variants": {"nn": {}, "ids": {}},
        "metrics": ["test/x"],
    }
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**spec, "reference": "nn"}))
    assert Sweep.load(path).reference == "nn"
    path.write_text(yaml.safe_dump({**spec, "reference": "cvae"}))
    with pytest.raises(ValueError, match=r"reference 'cvae' is not a variant"):
        Sweep.load(path)


def test_restarts_are_compared_per_trunk_with_a_paired_test_over_trunks():
    """Two trunks (seeds 0, 1) x two restarts: each side is averaged over a trunk's restarts
    (ref 1.5 / 4.0, other 2.5 / 5.5), the differences +1.0 / +1.5 are tested against 0 over the
    2 trunks: t = 1.25 / (0.354 / sqrt 2) = 5 on 1 degree of freedom, p = 1 - 2 atan(5) / pi."""
    from intentlab.report import trunk_comparison

    seeds = ["0", "0r1", "1", "1r1"]

    def row(name, values):
        by_seed = {s: {"test/a": v} for s, v in zip(seeds, values)}
        return Row(name, {"test/a": values}, seeds, [], by_seed)

    rows = [row("ref", [1.0, 2.0, 3.0, 5.0]), row("other", [2.0, 3.0, 5.0, 6.0])]
    md = trunk_comparison(["test/a"], rows, "ref")
    p = 1 - 2 * math.atan(5.0) / math.pi
    # within trunks: cell variances 0.5, 2, 0.5, 0.5 pooled on 4 df = 0.875; the mean difference
    # has variance 0.875 (1/2 + 1/2 + 1/2 + 1/2) / 2^2, t = 1.25 / sqrt(0.4375) = 1.890 on 4 df
    t = 1.25 / math.sqrt(0.4375)
    u = t * t / (t * t + 4)  # Student's t on 4 df: 1 - F(t) = (1 - sqrt(u) (1 + (1 - u) / 2)) / 2
    p_within = 1 - math.sqrt(u) * (1 + (1 - u) / 2)
    assert (
        f"| other | +1.250 (p = {p:.3f}, within p = {p_within:.3f}; 0: +1.000, 1: +1.500) |" in md
    )
    assert "held fixed" in md
    # a trunk missing on one side is left out; one trunk left has no paired test, but a
    # within-trunk one (cells 0.5 and 0.5 on 2 df: t = 1 / sqrt(0.5 (1/2 + 1/2)) on 2 df)
    rows[1].by_seed.pop("1")
    rows[1].by_seed.pop("1r1")
    t = 1 / math.sqrt(0.5)
    p_within = 1 - t / math.sqrt(2 + t * t)  # Student's t on 2 df, two-sided
    assert (
        f"| other | +1.000 (p = n/a, within p = {p_within:.3f}; 0: +1.000) |"
        in trunk_comparison(["test/a"], rows, "ref")
    )

    # a sweep without restarts gets no such table, unless its variants share an upstream child
    def plain_row(name, values):
        return Row(
            name,
            {"test/a": values},
            ["0", "1"],
            [],
            {"0": {"test/a": values[0]}, "1": {"test/a": values[1]}},
        )

    plain = [plain_row("ref", [1.0, 2.0]), plain_row("b", [2.0, 4.0])]
    assert trunk_comparison(["test/a"], plain, "ref") == ""
    paired = trunk_comparison(["test/a"], plain, "ref", shared_upstream=True)
    assert "start from the same upstream checkpoint" in paired
    # differences +1, +2: t = 1.5 / (0.707 / sqrt 2) = 3 on 1 degree of freedom
    # one run a cell: no spread inside a trunk, so no within-trunk test
    assert (
        f"| b | +1.500 (p = {1 - 2 * math.atan(3.0) / math.pi:.3f}, within p = n/a; "
        "0: +1.000, 1: +2.000) |" in paired
    )


def test_the_bar_plot_shows_every_run_as_a_dot_coloured_by_its_trunk():
    """Bars are the means; each run is a dot at its variant's bar, one colour per trunk, with the
    restarts of a trunk in that trunk's colour and a run lacking the metric left out."""
    import matplotlib.pyplot as plt
    import numpy as np

    from intentlab.report import bar_figure

    def row(name, by_seed):
        values = {"test/a": [v["test/a"] for v in by_seed.values() if "test/a" in v]}
        return Row(name, values, list(by_seed), [], by_seed)

    rows = [
        row("ref", {"0": {"test/a": 1.0}, "0r1": {"test/a": 3.0}, "1": {"test/a": 5.0}}),
        row("b", {"0": {"test/a": 2.0}, "1": {}}),
    ]
    fig = bar_figure(["test/a"], rows)
    ax = fig.axes[0]
    assert [round(b.get_height(), 6) for b in ax.patches] == [3.0, 2.0]
    dots = {c.get_label(): c for c in ax.collections if c.get_label().startswith("seed")}
    assert set(dots) == {"seed 0", "seed 1"}
    zero, one = dots["seed 0"].get_offsets(), dots["seed 1"].get_offsets()
    assert sorted(np.asarray(zero)[:, 1].tolist()) == [1.0, 2.0, 3.0]
    assert np.asarray(one)[:, 1].tolist() == [5.0]  # run "1" of b has no test/a
    assert np.round(np.asarray(zero)[:, 0]).tolist() == [0.0, 0.0, 1.0]  # at their variants' bars
    assert not np.allclose(dots["seed 0"].get_facecolor(), dots["seed 1"].get_facecolor())
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["seed 0", "seed 1"]
    plt.close(fig)


def test_a_time_known_only_in_part_is_a_lower_bound_the_larger_of_what_was_seen(
    tmp_path, monkeypatch
):
    from mlflow import MlflowClient

    from intentlab.report import collect
    from intentlab.sweep import PARENT_TAG, SEED_TAG, VARIANT_TAG

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(uri)
    exp = client.create_experiment("times", artifact_location=str(tmp_path / "a"))
    parent = client.create_run(exp, tags={PARENT_TAG: "times"}).info.run_id
    for variant, seed, times in [
        ("whole", 0, {"train_time_s": "300.0", "wall_time_s": "100.0"}),
        ("whole", 1, {"train_time_s": "500.0"}),
        ("resumed", 0, {"train_time_partial_s": "80.0", "wall_time_s": "120.0"}),
        ("resumed", 1, {"train_time_partial_s": "200.0", "wall_time_s": "150.0"}),
    ]:
        tags = {"mlflow.parentRunId": parent, VARIANT_TAG: variant, SEED_TAG: str(seed), **times}
        run = client.create_run(exp, tags=tags).info.run_id
        client.log_metric(run, "test/a", 1.0)
        client.set_terminated(run)
    _, _, metrics, rows = collect("times", ["test/a"])
    by_name = {row.variant: row for row in rows}
    assert by_name["whole"].wall_s == [300.0, 500.0] and not by_name["whole"].wall_lower_bound
    assert by_name["resumed"].wall_s == [120.0, 200.0] and by_name["resumed"].wall_lower_bound
    cells = {c[0]: c[-1] for c in table(metrics, rows)[1][1:]}
    assert cells == {"whole": "400 s", "resumed": ">= 160 s"}

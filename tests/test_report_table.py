"""The report table's cells: mean ± sample std over seeds, a lone seed's value without a spread."""

import math

from intentlab.report import Row, mean_std, table


def test_mean_std_is_the_sample_std_and_undefined_for_one_value():
    mean, std = mean_std([1.0, 2.0, 4.0])
    assert math.isclose(mean, 7 / 3) and math.isclose(std, math.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2))
    mean, std = mean_std([0.5])
    assert mean == 0.5 and math.isnan(std)
    assert all(math.isnan(v) for v in mean_std([]))


def test_table_shows_a_single_seed_without_a_spread():
    rows = [Row("two", {"test/a": [0.25, 0.75]}, ["0", "1"], [10.0, 30.0]),
            Row("one", {"test/a": [0.5]}, ["0"], [12.0]),
            Row("none", {}, ["0"], [])]
    md, cells = table(["test/a"], rows)
    header, two, one, none = cells
    assert header == ["variant", "test/a", "seeds", "wall time / run"]
    assert two == ["two", f"0.500 ± {math.sqrt(0.125):.3f}", "2 (0,1)", "20 s"]
    assert one == ["one", "0.500", "1 (0)", "12 s"]
    assert none == ["none", "n/a", "1 (0)", "n/a"]
    assert md.splitlines()[3] == "| one | 0.500 | 1 (0) | 12 s |"

"""grasplab_train.summary: balanced accuracy from eval's counts, the lowest family, and the stores' mean."""

import json

import pytest

from grasplab_train import summary


def row(folder, tp, fn, tn, fp, roc=0.95, scenes=4):
    c = {"threshold": 0.5, "tp": tp, "fn_": fn, "tn": tn, "fp": fp, "hard_tn": 0, "hard": 0}
    return {"folder": folder, "scenes": scenes, "counts": [c, dict(c, threshold=0.9)], "roc_area": roc}


def report(*rows_):
    return {"balanced": list(rows_)}


def test_counts_ba_is_the_mean_of_recall_and_specificity():
    assert summary.counts_ba({"tp": 9, "fn_": 1, "tn": 7, "fp": 3}) == pytest.approx((0.9 + 0.7) / 2)
    # no positives: recall 0, not a division by zero
    assert summary.counts_ba({"tp": 0, "fn_": 0, "tn": 4, "fp": 0}) == pytest.approx(0.5)


def test_summary_lists_the_lowest_family_and_those_under_the_target():
    r = report(row("all", 90, 10, 85, 15), row("bullet/b-heap", 40, 10, 45, 5), row("bullet/b-blocks", 50, 0, 40, 10))
    lines, mean = summary.summarise({"a": r}, [], 0.9)
    assert mean is None
    line = lines[1]
    assert line.startswith("a")
    assert "0.875" in line  # the "all" row: (0.9 + 0.85) / 2
    assert "b-heap 0.850" in line.split(";")[0]  # lowest: (0.8 + 0.9) / 2 = 0.85 against 0.9
    assert "b-heap 0.850" in line.split(";")[1] and "b-blocks" not in line.split(";")[1]


def test_mean_is_over_the_named_stores_only(tmp_path):
    a = report(row("all", 90, 10, 90, 10))  # 0.9
    b = report(row("all", 80, 20, 80, 20))  # 0.8
    c = report(row("all", 10, 90, 10, 90))  # 0.1, printed but not averaged
    _, mean = summary.summarise({"a": a, "b": b, "c": c}, ["a", "b"], 0.9)
    assert mean == pytest.approx(0.85)
    for name, rep in (("a", a), ("b", b), ("c", c)):
        (tmp_path / f"t-{name}.json").write_text(json.dumps(rep))
    assert summary.main(["--tag", "t", "--dir", str(tmp_path), "--stores", "a", "b", "c", "--average", "a", "b"]) == 0
    assert summary.main(["--tag", "t", "--dir", str(tmp_path), "--stores", "a", "missing"]) == 1


def test_a_store_of_one_folder_is_its_own_all_row():
    # eval prints no "all" row above a single folder; its one row is the store's figure.
    lines, mean = summary.summarise({"c": report(row("eval-clutter/clutter", 90, 10, 80, 20))}, ["c"], 0.9)
    assert mean == pytest.approx(0.85)
    assert "clutter 0.850" in lines[1]


def test_against_gives_each_store_and_family_the_other_figure_and_the_difference(tmp_path):
    new = report(row("all", 90, 10, 90, 10), row("bullet/b-blocks", 45, 5, 45, 5))  # 0.9, 0.9
    old = report(row("all", 85, 15, 85, 15), row("bullet/b-blocks", 44, 6, 44, 6))  # 0.85, 0.88
    lines, mean = summary.summarise({"s": new}, ["s"], 0.9, {"s": old})
    assert mean == pytest.approx(0.9)
    assert "(0.850, +5.00)" in lines[1]
    assert any("b-blocks" in line and "0.900 (0.880, +2.00)" in line for line in lines)
    assert "mean of s: 0.900 (0.850, +5.00)" in lines
    for tag, rep in (("new", new), ("old", old)):
        (tmp_path / f"{tag}-s.json").write_text(json.dumps(rep))
    assert summary.main(["--tag", "new", "--against", "old", "--dir", str(tmp_path), "--stores", "s"]) == 0
    assert summary.main(["--tag", "new", "--against", "gone", "--dir", str(tmp_path), "--stores", "s"]) == 1

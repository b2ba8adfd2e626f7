"""The paired scene bootstrap of grasplab_train.paired on small hand-made --poses-json files."""

import json

import pytest

from grasplab_train import paired


def write(path, scenes):
    """scenes: [(scene id, [(score, positive), ...]), ...] as eval --poses-json lines."""
    path.write_text("".join(json.dumps({"scene": s, "folder": "f", "name": f"s{s}", "poses": [
        {"x": 1.0, "y": 2.0, "theta": 0.0, "score": sc, "positive": pos, "hard": False, "robustness": 0.0,
         "unread": False} for sc, pos in poses]}) + "\n" for s, poses in scenes))
    return path


def test_the_difference_is_the_pooled_balanced_accuracies_and_its_sign_is_sure_when_every_scene_agrees(tmp_path):
    # A gets every pose right; B misses one positive in each of the four scenes (recall 1/2, specificity 1).
    a = write(tmp_path / "a.jsonl", [(s, [(0.9, True), (0.8, True), (0.1, False), (0.2, False)]) for s in range(4)])
    b = write(tmp_path / "b.jsonl", [(s, [(0.9, True), (0.3, True), (0.1, False), (0.2, False)]) for s in range(4)])
    result = paired.compare([a], [b], resamplings=500)
    assert result["a.jsonl"]["difference"] == pytest.approx(1.0 - 0.75)
    assert result["a.jsonl"]["a_above"] == 1.0 and result["a.jsonl"]["low"] == pytest.approx(0.25)
    assert result["a.jsonl"]["scenes"] == 4
    # The same model against itself: nothing between them in any resampling.
    same = paired.compare([a, b], [a, b], resamplings=200)
    assert same["mean"] == {"difference": 0.0, "low": 0.0, "high": 0.0, "a_above": 0.0}


def test_scenes_that_disagree_give_an_interval_across_zero(tmp_path):
    # A is better on half the scenes and worse on the other half by as much: the interval spans zero.
    a = write(tmp_path / "a.jsonl", [(s, [(0.9 if s % 2 else 0.3, True), (0.1, False)]) for s in range(20)])
    b = write(tmp_path / "b.jsonl", [(s, [(0.3 if s % 2 else 0.9, True), (0.1, False)]) for s in range(20)])
    r = paired.compare([a], [b], resamplings=2000)["a.jsonl"]
    assert r["difference"] == pytest.approx(0.0) and r["low"] < 0 < r["high"] and 0.2 < r["a_above"] < 0.8


def test_files_of_other_poses_or_scenes_are_refused(tmp_path):
    a = write(tmp_path / "a.jsonl", [(1, [(0.9, True), (0.1, False)]), (2, [])])
    other_class = write(tmp_path / "b.jsonl", [(1, [(0.9, False), (0.1, False)])])
    other_scene = write(tmp_path / "c.jsonl", [(3, [(0.9, True), (0.1, False)])])
    with pytest.raises(ValueError, match="poses differ"):
        paired.compare([a], [other_class])
    with pytest.raises(ValueError, match="different scenes"):
        paired.compare([a], [other_scene])
    with pytest.raises(SystemExit, match="same number"):
        paired.main(["--a", str(a), "--b", str(a), str(other_scene)])

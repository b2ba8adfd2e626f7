"""Shared errors and the mean-score ensemble of grasplab_train.agree on small hand-made --poses-json files."""

import json

import pytest

from grasplab_train import agree


def write(path, poses, scene=1):
    """poses: [(score, positive, robustness, hard), ...], one scene's eval --poses-json line."""
    path.write_text(json.dumps({"scene": scene, "folder": "f", "name": "s", "poses": [
        {"x": float(i), "y": 2.0, "theta": 0.0, "score": sc, "positive": pos, "hard": hard, "robustness": rob,
         "unread": False} for i, (sc, pos, rob, hard) in enumerate(poses)]}) + "\n")
    return path


def test_errors_all_models_make_are_counted_once_and_the_ensemble_averages_scores(tmp_path):
    # Four positives (robustness 0.1, 0.3, 0.5, 0.9) and two negatives (one hard). Both models miss the 0.1
    # positive and the hard negative; A alone misses the 0.3 positive, B alone the 0.5 one (by less).
    classes = [(True, 0.1, False), (True, 0.3, False), (True, 0.5, False), (True, 0.9, False),
               (False, 0.0, True), (False, 0.0, False)]
    a_scores = [0.2, 0.1, 0.9, 0.9, 0.7, 0.1]
    b_scores = [0.3, 0.9, 0.4, 0.9, 0.6, 0.2]
    a = write(tmp_path / "a.jsonl", [(s, *c) for s, c in zip(a_scores, classes)])
    b = write(tmp_path / "b.jsonl", [(s, *c) for s, c in zip(b_scores, classes)])
    r = agree.agree([[a], [b]])["a.jsonl"]
    assert r["poses"] == 6
    # Each: recall 2/4, specificity 1/2.
    assert r["balanced"] == [pytest.approx(0.5), pytest.approx(0.5)]
    # Mean scores 0.25, 0.5, 0.65, 0.9, 0.65, 0.15: one positive missed, the hard negative passed.
    assert r["ensemble"] == pytest.approx(0.5 * (3 / 4 + 1 / 2))
    assert r["all_wrong"] == pytest.approx(2 / 6)
    assert r["share_of_errors"] == [pytest.approx(2 / 3), pytest.approx(2 / 3)]
    g = r["groups"]
    assert g["positives, robustness (0, 0.2]"] == (1.0, 1)
    assert g["positives, robustness (0.2, 0.4]"] == (0.0, 1)
    assert g["hard negatives"] == (1.0, 1) and g["other negatives"] == (0.0, 1)


def test_a_model_against_itself_shares_every_error(tmp_path):
    a = write(tmp_path / "a.jsonl", [(0.2, True, 0.5, False), (0.9, True, 0.5, False), (0.6, False, 0.0, False)])
    r = agree.agree([[a, a], [a, a]])
    assert r["mean"]["share_of_errors"] == [pytest.approx(1.0)] * 2
    assert r["mean"]["ensemble"] == pytest.approx(r["mean"]["balanced"][0])


def test_files_of_other_poses_or_counts_are_refused(tmp_path):
    a = write(tmp_path / "a.jsonl", [(0.9, True, 0.5, False), (0.1, False, 0.0, False)])
    other = write(tmp_path / "b.jsonl", [(0.9, True, 0.5, False), (0.1, True, 0.5, False)])
    other_scene = write(tmp_path / "c.jsonl", [(0.9, True, 0.5, False), (0.1, False, 0.0, False)], scene=2)
    for b in (other, other_scene):
        with pytest.raises(ValueError, match="different poses"):
            agree.agree([[a], [b]])
    with pytest.raises(SystemExit, match="same number"):
        agree.main(["--model", str(a), "--model", str(a), str(a)])
    with pytest.raises(SystemExit, match="at least two"):
        agree.main(["--model", str(a)])

"""Do several models miss the same poses? Shared errors and the mean-score ensemble, from `eval --poses-json`.

Models evaluated on one store score the same poses (the draw follows the store, not the model). This reads
k models' files for the same stores and reports, per store and as the mean over stores:

- each model's balanced accuracy at the threshold, and that of the mean of the k scores (an ensemble);
- the share of poses that every model gets wrong, and how much of each model's errors that is;
- for positives by their exact robustness, and for hard and other negatives, the share all k get wrong.

Errors that every model makes are what no seed, recipe variant or average of them removes: if they are
most of a model's errors, the gap is in what the models are shown, not in how any one of them was trained.

    python -m grasplab_train.agree --model A-bst3.jsonl A-mst3.jsonl --model B-bst3.jsonl B-mst3.jsonl …
"""

import argparse
import json
from pathlib import Path

import numpy as np

#: Upper edges of the robustness bins the positives are reported in (a positive's robustness is > 0).
ROBUSTNESS_BINS = (0.2, 0.4, 0.6, 1.0)


def read_store(path: Path) -> np.ndarray:
    """An `eval --poses-json` file's poses in file order, as an array [N, 8] with the columns scene, x, y,
    theta, score, positive, robustness, hard."""
    rows = []
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        r = json.loads(line)
        for p in r["poses"]:
            rows.append([r["scene"], p["x"], p["y"], p["theta"], p["score"], float(p["positive"]),
                         p["robustness"], float(p["hard"])])
    return np.array(rows, dtype=float).reshape(-1, 8)


def balanced(wrong: np.ndarray, positive: np.ndarray) -> float:
    """Balanced accuracy from per-pose errors and classes."""
    recall = 1 - wrong[positive].mean() if positive.any() else 1.0
    specificity = 1 - wrong[~positive].mean() if (~positive).any() else 1.0
    return 0.5 * (recall + specificity)


def store_report(stores: list, threshold: float) -> dict:
    """The report for one store from each model's array (`read_store`); refuses arrays whose poses differ."""
    first = stores[0]
    for s in stores[1:]:
        if s.shape != first.shape or not np.array_equal(s[:, [0, 1, 2, 3, 5]], first[:, [0, 1, 2, 3, 5]]):
            raise ValueError("the models' files hold different poses for the same store")
    positive = first[:, 5] > 0.5
    scores = np.stack([s[:, 4] for s in stores])
    wrong = (scores >= threshold) != positive
    every = wrong.all(0)
    ensemble = (scores.mean(0) >= threshold) != positive
    robustness, hard = first[:, 6], first[:, 7] > 0.5
    groups, lo = {}, 0.0
    for hi in ROBUSTNESS_BINS:
        m = positive & (robustness > lo) & (robustness <= hi)
        groups[f"positives, robustness ({lo:g}, {hi:g}]"] = (float(every[m].mean()) if m.any() else None, int(m.sum()))
        lo = hi
    for name, m in (("hard negatives", ~positive & hard), ("other negatives", ~positive & ~hard)):
        groups[name] = (float(every[m].mean()) if m.any() else None, int(m.sum()))
    return {
        "poses": int(len(first)),
        "balanced": [balanced(w, positive) for w in wrong],
        "ensemble": balanced(ensemble, positive),
        "all_wrong": float(every.mean()),
        "share_of_errors": [float(every.sum() / max(1, w.sum())) for w in wrong],
        "groups": groups,
    }


def agree(models: list, threshold: float = 0.5) -> dict:
    """Per store (keyed by the first model's file name) and `"mean"` over the stores, from `models`: one
    list of files per model, the same stores in the same order."""
    if len(models) < 2:
        raise ValueError("give at least two --model")
    if len({len(m) for m in models}) != 1:
        raise ValueError("every --model needs the same number of files")
    out = {}
    for files in zip(*models):
        out[Path(files[0]).name] = store_report([read_store(f) for f in files], threshold)
    reports = list(out.values())
    out["mean"] = {
        "balanced": list(np.mean([r["balanced"] for r in reports], axis=0)),
        "ensemble": float(np.mean([r["ensemble"] for r in reports])),
        "all_wrong": float(np.mean([r["all_wrong"] for r in reports])),
        "share_of_errors": list(np.mean([r["share_of_errors"] for r in reports], axis=0)),
    }
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, nargs="+", action="append", required=True,
                    help="one model's eval --poses-json files, the same stores in the same order for every model")
    ap.add_argument("--threshold", type=float, default=0.5)
    args = ap.parse_args(argv)
    try:
        result = agree(args.model, args.threshold)
    except (ValueError, OSError, KeyError, json.JSONDecodeError) as e:
        raise SystemExit(f"agree: {e}") from e
    for name, r in result.items():
        each = " ".join(f"{b:.3f}" for b in r["balanced"])
        shares = " ".join(f"{s:.2f}" for s in r["share_of_errors"])
        print(f"{name}: balanced accuracy {each}, mean score {r['ensemble']:.3f}; all wrong on "
              f"{r['all_wrong']:.1%} of the poses, that is {shares} of each model's errors")
        for g, (share, n) in r.get("groups", {}).items():
            if share is not None:
                print(f"  {g}: all wrong on {share:.1%} of {n}")


if __name__ == "__main__":
    main()

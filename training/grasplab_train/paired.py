"""Is one model's balanced accuracy above another's on the same poses? A paired bootstrap over scenes.

`grasplab eval … --poses-json FILE` writes every pose of the balanced accuracy with its score, a scene a line.
Two models evaluated on one store score the same poses (the draw follows the store, not the model), so their
difference can be resampled scene by scene: each resampling draws the store's scenes with replacement, pools
their poses and takes the difference of the two balanced accuracies at the threshold. Scenes, not poses, are
the unit, since the poses of one scene share its parts, its sensor and its misses. What this measures is how
much the chosen test scenes decide the difference; how much a training seed moves it is not in it.

    python -m grasplab_train.paired --a A-bst3.jsonl A-mst3.jsonl --b B-bst3.jsonl B-mst3.jsonl

prints, per pair of files, the point difference (A − B), its 95 % interval and the share of resamplings in
which A is above B, then the same for the mean over the pairs (each set resampled on its own).
"""

import argparse
import json
from pathlib import Path

import numpy as np


def read_poses(path: Path) -> dict:
    """Scene id → float array [N, 2] of (score, positive) from an `eval --poses-json` file; scenes without
    poses are left out."""
    scenes = {}
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        r = json.loads(line)
        if r["poses"]:
            scenes[r["scene"]] = np.array([[p["score"], float(p["positive"])] for p in r["poses"]], dtype=float)
    return scenes


def scene_counts(a: dict, b: dict, threshold: float):
    """Per scene, both models' (tp, fn, tn, fp) at `threshold`, as arrays [S, 4]; refuses files whose scenes or
    pose classes differ, since then the poses are not the same ones."""
    if sorted(a) != sorted(b):
        raise ValueError(f"the two files hold different scenes ({len(a)} and {len(b)})")
    for k in a:
        if not np.array_equal(a[k][:, 1], b[k][:, 1]):
            raise ValueError(f"scene {k}: the two files' poses differ")

    def counts(m: dict) -> np.ndarray:
        rows = []
        for k in sorted(m):
            s, y = m[k][:, 0] >= threshold, m[k][:, 1] > 0.5
            rows.append([np.sum(s & y), np.sum(~s & y), np.sum(~s & ~y), np.sum(s & ~y)])
        return np.array(rows, dtype=float)

    return counts(a), counts(b)


def balanced(counts: np.ndarray) -> np.ndarray:
    """Balanced accuracy of pooled (tp, fn, tn, fp) counts, over the last axis."""
    tp, fn, tn, fp = (counts[..., i] for i in range(4))
    return 0.5 * (tp / np.maximum(1, tp + fn) + tn / np.maximum(1, tn + fp))


def resampled_differences(ca: np.ndarray, cb: np.ndarray, resamplings: int, rng) -> np.ndarray:
    """A − B's balanced accuracy in each of `resamplings` draws of the scenes with replacement."""
    idx = rng.integers(0, len(ca), size=(resamplings, len(ca)))
    return balanced(ca[idx].sum(1)) - balanced(cb[idx].sum(1))


def summary(point: float, diffs: np.ndarray) -> dict:
    """The point difference, its 95 % interval and the share of resamplings with A above B."""
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return {"difference": float(point), "low": float(lo), "high": float(hi), "a_above": float(np.mean(diffs > 0))}


def compare(a_files, b_files, threshold=0.5, resamplings=4000, seed=7) -> dict:
    """Each pair of files' summary, keyed by A's file name, and `"mean"`'s over all pairs."""
    if len(a_files) != len(b_files) or not a_files:
        raise ValueError("--a and --b need the same number of files, at least one")
    rng = np.random.default_rng(seed)
    out, points, all_diffs = {}, [], []
    for fa, fb in zip(a_files, b_files):
        ca, cb = scene_counts(read_poses(fa), read_poses(fb), threshold)
        point = float(balanced(ca.sum(0)) - balanced(cb.sum(0)))
        diffs = resampled_differences(ca, cb, resamplings, rng)
        out[Path(fa).name] = summary(point, diffs) | {"scenes": len(ca)}
        points.append(point)
        all_diffs.append(diffs)
    out["mean"] = summary(float(np.mean(points)), np.mean(all_diffs, axis=0))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", type=Path, nargs="+", required=True, help="model A's eval --poses-json files")
    ap.add_argument("--b", type=Path, nargs="+", required=True, help="model B's, on the same stores in order")
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--resamplings", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    try:
        result = compare(args.a, args.b, args.threshold, args.resamplings, args.seed)
    except (ValueError, OSError, KeyError, json.JSONDecodeError) as e:
        raise SystemExit(f"paired: {e}") from e
    for name, r in result.items():
        scenes = f" ({r['scenes']} scenes)" if "scenes" in r else ""
        print(f"{name}: A − B {r['difference']:+.4f}, 95 % [{r['low']:+.4f}, {r['high']:+.4f}], "
              f"A above B in {r['a_above']:.1%} of resamplings{scenes}")


if __name__ == "__main__":
    main()

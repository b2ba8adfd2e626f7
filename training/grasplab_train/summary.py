"""One model's balanced accuracy across the evaluation stores, from `grasplab eval --json` reports.

`training/stores.sh eval MODELS TAG` writes one report a store (`TAG-S.json`); this reads them and prints
each store's balanced accuracy at 0.5 (its "all" row, SPEC §9), its ROC area, its lowest family, every
family under the target, and the mean over the named stores (the README's pybullet six-draw average),
so a retrained model is compared with the shipped one by the same figures the README gives.

    python -m grasplab_train.summary --tag ship --dir /tmp/eval --stores west fst bst3 … --average bst3 …
"""

import argparse
import json
import sys
from pathlib import Path


def counts_ba(c: dict) -> float:
    """The balanced accuracy of one threshold's counts (`BalancedCounts`: tp, fn_, tn, fp)."""
    recall = c["tp"] / max(c["tp"] + c["fn_"], 1)
    specificity = c["tn"] / max(c["tn"] + c["fp"], 1)
    return (recall + specificity) / 2


def rows(report: dict) -> dict:
    """A report's balanced-accuracy rows by folder: (balanced accuracy at 0.5, ROC area, scenes)."""
    out = {}
    for r in report.get("balanced", []):
        # counts[0] is the first of BALANCED_THRESHOLDS, 0.5.
        out[r["folder"]] = (counts_ba(r["counts"][0]), r.get("roc_area"), r["scenes"])
    return out


def summarise(reports: dict, average: list, target: float) -> tuple:
    """Lines of the table for `reports` (store → report) and the mean over the `average` stores' "all" rows
    (None when one is missing)."""
    lines = [f"{'store':<10} {'BA':>6} {'ROC':>6}  lowest family; families under {target}"]
    alls = {}
    for store, report in reports.items():
        r = rows(report)
        # eval writes an "all" row only above one folder: a store of one family is its own all.
        if "all" not in r and len(r) == 1:
            r["all"] = next(iter(r.values()))
        if "all" not in r:
            lines.append(f"{store:<10} (no balanced-accuracy rows)")
            continue
        ba, roc, _ = r["all"]
        alls[store] = ba
        families = {k: v for k, v in r.items() if k != "all"}
        lowest = min(families.items(), key=lambda kv: kv[1][0]) if families else None
        under = [f"{k.rsplit('/', 1)[-1]} {v[0]:.3f}" for k, v in sorted(families.items()) if v[0] < target]
        roc_s = f"{roc:.3f}" if roc is not None else "  -  "
        low_s = f"{lowest[0].rsplit('/', 1)[-1]} {lowest[1][0]:.3f}" if lowest else "-"
        lines.append(f"{store:<10} {ba:6.3f} {roc_s:>6}  {low_s}; " + (", ".join(under) if under else "none"))
    mean = None
    if average and all(s in alls for s in average):
        mean = sum(alls[s] for s in average) / len(average)
        lines.append(f"mean of {' '.join(average)}: {mean:.3f}")
    return lines, mean


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tag", required=True, help="the reports' prefix: DIR/TAG-STORE.json")
    ap.add_argument("--dir", type=Path, required=True, help="where the reports are")
    ap.add_argument("--stores", nargs="+", required=True, help="stores in the order to print them")
    ap.add_argument("--average", nargs="*", default=[], help="stores whose balanced accuracies are averaged")
    ap.add_argument("--target", type=float, default=0.9, help="families under this are listed (0.9: Depth-IR)")
    a = ap.parse_args(argv)
    reports = {}
    for s in a.stores:
        p = a.dir / f"{a.tag}-{s}.json"
        if not p.exists():
            print(f"no report {p}", file=sys.stderr)
            return 1
        reports[s] = json.loads(p.read_text())
    lines, _ = summarise(reports, a.average, a.target)
    print(f"{a.tag}:")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""One model's balanced accuracy across the evaluation stores, from `grasplab eval --json` reports.

`training/stores.sh eval MODELS TAG` writes one report a store (`TAG-S.json`); this reads them and prints
each store's balanced accuracy at 0.5 (its "all" row, SPEC §9), its ROC area, its lowest family, every
family under the target, and the mean over the named stores (the README's pybullet six-draw average),
so a retrained model is compared with the shipped one by the same figures the README gives. With
`--against TAG2` (another model's reports on the same stores) each store and each family also gets the
other model's figure and the difference in points.

    python -m grasplab_train.summary --tag tr85 --against ship --dir /tmp/eval --stores west … --average bst3 …
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .paired import balanced


def counts_ba(c: dict) -> float:
    """The balanced accuracy of one threshold's counts (`BalancedCounts`: tp, fn_, tn, fp), by `paired`'s formula."""
    return float(balanced(np.array([c["tp"], c["fn_"], c["tn"], c["fp"]], dtype=float)))


def rows(report: dict) -> dict:
    """A report's balanced-accuracy rows by folder: (balanced accuracy at 0.5, ROC area, scenes). A store
    of one folder gets that row as its "all" too, since eval writes an "all" row only above several."""
    out = {}
    for r in report.get("balanced", []):
        # counts[0] is the first of BALANCED_THRESHOLDS, 0.5.
        out[r["folder"]] = (counts_ba(r["counts"][0]), r.get("roc_area"), r["scenes"])
    if "all" not in out and len(out) == 1:
        out["all"] = next(iter(out.values()))
    return out


def short(folder: str) -> str:
    """A family's name without its store folder (bullet/b-heap → b-heap)."""
    return folder.rsplit("/", 1)[-1]


def summarise(reports: dict, average: list, target: float, against: dict | None = None) -> tuple:
    """Lines of the table for `reports` (store → report), with `against` (store → another model's report)
    beside when given, and the mean over the `average` stores' "all" rows (None when one is missing)."""
    vs = " (against, points)" if against else ""
    lines = [f"{'store':<10} {'BA':>6}{vs} {'ROC':>6}  lowest family; families under {target}"]
    alls, family_lines = {}, []
    # Each report's rows once: the store lines and the mean below both read them.
    other = {s: rows(r) for s, r in (against or {}).items()}
    for store, report in reports.items():
        r = rows(report)
        if "all" not in r:
            lines.append(f"{store:<10} (no balanced-accuracy rows)")
            continue
        o = other.get(store, {})
        ba, roc, _ = r["all"]
        alls[store] = ba
        families = {k: v for k, v in r.items() if k != "all"}
        lowest = min(families.items(), key=lambda kv: kv[1][0]) if families else None
        under = [f"{short(k)} {v[0]:.3f}" for k, v in sorted(families.items()) if v[0] < target]
        roc_s = f"{roc:.3f}" if roc is not None else "  -  "
        low_s = f"{short(lowest[0])} {lowest[1][0]:.3f}" if lowest else "-"
        delta = f" ({o['all'][0]:.3f}, {100 * (ba - o['all'][0]):+.2f})" if "all" in o else (" " * 17 if against else "")
        lines.append(f"{store:<10} {ba:6.3f}{delta} {roc_s:>6}  {low_s}; " + (", ".join(under) if under else "none"))
        for k, v in sorted(families.items()):
            if k in o:
                family_lines.append(f"  {store:<10} {short(k):<12} {v[0]:.3f} ({o[k][0]:.3f}, {100 * (v[0] - o[k][0]):+.2f})")
    mean = None
    if average and all(s in alls for s in average):
        mean = sum(alls[s] for s in average) / len(average)
        line = f"mean of {' '.join(average)}: {mean:.3f}"
        if against and all("all" in other.get(s, {}) for s in average):
            other_mean = sum(other[s]["all"][0] for s in average) / len(average)
            line += f" ({other_mean:.3f}, {100 * (mean - other_mean):+.2f})"
        lines.append(line)
    if family_lines:
        lines.append("families (against, points):")
        lines.extend(family_lines)
    return lines, mean


def read_reports(directory: Path, tag: str, stores: list) -> dict | None:
    """The reports DIR/TAG-S.json of `stores`, or None (and a message) when one is missing."""
    reports = {}
    for s in stores:
        p = directory / f"{tag}-{s}.json"
        if not p.exists():
            print(f"no report {p}", file=sys.stderr)
            return None
        reports[s] = json.loads(p.read_text())
    return reports


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tag", required=True, help="the reports' prefix: DIR/TAG-STORE.json")
    ap.add_argument("--against", help="another model's prefix on the same stores, printed beside")
    ap.add_argument("--dir", type=Path, required=True, help="where the reports are")
    ap.add_argument("--stores", nargs="+", required=True, help="stores in the order to print them")
    ap.add_argument("--average", nargs="*", default=[], help="stores whose balanced accuracies are averaged")
    ap.add_argument("--target", type=float, default=0.9, help="families under this are listed (0.9: Depth-IR)")
    a = ap.parse_args(argv)
    reports = read_reports(a.dir, a.tag, a.stores)
    against = read_reports(a.dir, a.against, a.stores) if a.against else None
    if reports is None or (a.against and against is None):
        return 1
    lines, _ = summarise(reports, a.average, a.target, against)
    print(f"{a.tag}" + (f" against {a.against}" if a.against else "") + ":")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Completes a model card for shipping: the `grasplab eval --json` report it was measured with
(`evaluation_through_tract`), the cards of the runs it was resumed from (`earlier_phases`, oldest
first) and a one-line `status`.

    python -m grasplab_train.card --card /tmp/tr/NAME.json --eval REPORT.json --store "how the store was made" \
        --status "what it reaches" [--earlier OLDER.json ...] --out ../models/NAME.json
"""

import argparse
import json
from pathlib import Path

SERVED_FORM = ("batch-norms folded into the layers before them; softmax over [failure, success] as sigmoid(l1 - l0) "
               "(training/grasplab_train/model.py ServedModel)")


def phases(card: dict) -> list:
    """A card's own run and the runs before it, oldest first."""
    return card.get("earlier_phases", []) + [{"data": card["data"], "training": card["training"]}]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--card", required=True, type=Path, help="the card train.py wrote")
    ap.add_argument("--eval", required=True, type=Path, help="grasplab eval --json REPORT.json of this model")
    ap.add_argument("--store", required=True, help="how the evaluated store was made")
    ap.add_argument("--status", required=True)
    ap.add_argument("--earlier", type=Path, nargs="*", default=[],
                    help="cards of the runs this one was resumed from, oldest first (their own earlier phases are kept)")
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)

    card = json.loads(args.card.read_text())
    earlier = []
    for p in args.earlier:
        earlier += phases(json.loads(p.read_text()))
    if earlier:
        card["earlier_phases"] = earlier
    report = json.loads(args.eval.read_text())
    card["evaluation_through_tract"] = {
        "command": f"grasplab eval --data STORE --model {card['name']} --all --json REPORT.json",
        "store": args.store,
        "scenes": len(report["scenes"]),
        "report": report,
    }
    card["status"] = args.status
    card["served_form"] = SERVED_FORM
    args.out.write_text(json.dumps(card, indent=2) + "\n")


if __name__ == "__main__":
    main()

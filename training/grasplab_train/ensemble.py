"""Join served models into one ONNX graph whose score is the mean of theirs (a score ensemble).

Each member keeps its own weights; the joined graph takes the patches of the first member's channels and
hands each other member the channels its card names (a Depth model gets the depth plane of an IR-depth
patch), then averages the members' success probabilities. The first member's card is the joined model's,
with its name, file and a `members` list changed, so the server and `grasplab eval` read it as any model:

    python -m grasplab_train.ensemble --out /tmp/ens/grasp-ir-depth \
        ../models/grasp-ir-depth.onnx ../models/grasp-depth.onnx

Measured, not shipped (docs/history.md, "An ensemble of the two models"): it runs every member's network,
so it costs about their sum.
"""

import argparse
import json
from pathlib import Path

import onnx
from onnx import TensorProto, compose, helper


def card_of(onnx_path: Path) -> dict:
    """The card (NAME.json) beside a served NAME.onnx."""
    return json.loads(onnx_path.with_suffix(".json").read_text())


def join(paths: list[Path], name: str) -> tuple[onnx.ModelProto, dict]:
    """The joined graph and its card. Every member must read a subset of the first member's channels."""
    if len(paths) < 2:
        raise ValueError("an ensemble needs two models or more")
    cards = [card_of(p) for p in paths]
    channels = cards[0]["channels"]
    served = [onnx.load(str(p)) for p in paths]
    nodes, inits = [], []
    outputs = []
    for i, (path, card, member) in enumerate(zip(paths, cards, served)):
        missing = [c for c in card["channels"] if c not in channels]
        if missing:
            raise ValueError(f"{path}: channels {missing} are not among the first model's {channels}")
        prefix = f"m{i}_"
        m = compose.add_prefix(member, prefix)
        patches = "patches"
        if card["channels"] != channels:
            # gather this member's planes, in its order, from the joined input
            index = [channels.index(c) for c in card["channels"]]
            inits.append(helper.make_tensor(f"{prefix}planes", TensorProto.INT64, [len(index)], index))
            patches = f"{prefix}input"
            nodes.append(helper.make_node("Gather", ["patches", f"{prefix}planes"], [patches], axis=1))
        rename = {f"{prefix}patches": patches, f"{prefix}poses": "poses"}
        for n in m.graph.node:
            n.input[:] = [rename.get(x, x) for x in n.input]
        nodes += list(m.graph.node)
        inits += list(m.graph.initializer)
        outputs.append(f"{prefix}success")
    nodes.append(helper.make_node("Mean", outputs, ["success"]))
    first = served[0]
    graph = helper.make_graph(nodes, name, list(first.graph.input), list(first.graph.output), inits)
    model = helper.make_model(graph, opset_imports=first.opset_import)
    onnx.checker.check_model(model)
    card = dict(cards[0])
    card.update(name=name, file=f"{name}.onnx", members=[c["name"] for c in cards])
    card["status"] = "score ensemble (mean success probability) of " + ", ".join(card["members"])
    return model, card


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="path without extension: writes .onnx and .json")
    ap.add_argument("models", nargs="+", type=Path, help="served NAME.onnx files, each with its NAME.json")
    args = ap.parse_args()
    model, card = join(args.models, args.out.name)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(args.out.with_suffix(".onnx")))
    args.out.with_suffix(".json").write_text(json.dumps(card, indent=1))
    print(f"{args.out}.onnx: mean of {', '.join(card['members'])}")


if __name__ == "__main__":
    main()

"""Re-export a trained checkpoint (NAME.pt) to ONNX, e.g. after a change of the served graph's form.

    python -m grasplab_train.export --pt ../models/grasp-ir-depth.pt --out ../models/grasp-ir-depth.onnx
"""

import argparse
from pathlib import Path

from .model import load_checkpoint
from .train import export_onnx


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pt", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)
    net = load_checkpoint(args.pt)
    export_onnx(net, args.out, net.channels)


if __name__ == "__main__":
    main()

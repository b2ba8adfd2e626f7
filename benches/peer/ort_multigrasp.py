"""The peer: onnxruntime (Python, 2 threads) running the same ONNX over the same multigrasp patches.

grasplab's number is its own multigrasp (SPEC §8: 165 patches x 900 poses, then 36 angles
re-evaluated at each patch's average positive position), timed inside the binary
(`timings_ms.inference` of `grasplab multigrasp --json`, patch extraction included). The peer gets
the patches ready-made (from `--save-patches`) and runs the ONNX as a plain client would: every
patch with the 900 grid poses, then the patches with positives again with their 36 angles. Both
are the median of several runs on the same machine.

    cargo build --release
    training/.venv/bin/pip install -r benches/peer/requirements.txt
    training/.venv/bin/python benches/peer/ort_multigrasp.py --scene 2017 --model grasp-ir-depth
"""

import argparse
import json
import math
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort

ROOT = Path(__file__).resolve().parents[2]


def grid_poses() -> np.ndarray:
    """The 900 poses of src/multigrasp.rs `grid_poses`, in the same order."""
    pos = [12.0, 62.0, 112.0, 162.0, 212.0]
    angles = [a * math.pi / 36 for a in range(36)]
    return np.array([(u, v, t) for v in pos for u in pos for t in angles], dtype=np.float32)


def circular_mean(thetas: np.ndarray) -> float:
    c, s = np.cos(2 * thetas).mean(), np.sin(2 * thetas).mean()
    return (math.atan2(s, c) / 2) % math.pi


def peer_multigrasp(sess, patches: np.ndarray, grid: np.ndarray, threshold: float, batch: int):
    n = len(patches)
    scores = []
    for i in range(0, n, batch):
        p = patches[i : i + batch]
        q = np.broadcast_to(grid, (len(p), *grid.shape)).copy()
        scores.append(sess.run(["success"], {"patches": p, "poses": q})[0])
    scores = np.concatenate(scores)
    found = []
    for k in range(n):
        pos = scores[k] >= threshold
        if pos.any():
            sel = grid[pos]
            found.append((k, sel[:, 0].mean(), sel[:, 1].mean(), circular_mean(sel[:, 2])))
    grasps = 0
    for i in range(0, len(found), batch):
        chunk = found[i : i + batch]
        p = patches[[k for k, *_ in chunk]]
        q = np.array(
            [[(u, v, a * math.pi / 36) for a in range(36)] for _, u, v, _ in chunk], dtype=np.float32
        )
        s = sess.run(["success"], {"patches": p, "poses": q})[0]
        grasps += int((s.max(axis=1) >= threshold).sum())
    return scores, grasps


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="grasp-ir-depth")
    ap.add_argument("--scene", type=int, default=2017, help="seed of the synthetic 640x480 scene")
    ap.add_argument("--bin", default=str(ROOT / "target" / "release" / "grasplab"))
    ap.add_argument("--models", type=Path, default=ROOT / "models", help="models folder (both sides read it)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="grasplab-peer-"))
    subprocess.run([args.bin, "synth", "--out", str(tmp / "s"), "--scenes", "1", "--seed", str(args.scene)],
                   check=True, capture_output=True)
    depth = next((tmp / "s").glob("*.depth.png"))
    ir = Path(str(depth).replace(".depth.png", ".ir.png"))
    meta = json.loads(Path(str(depth).replace(".depth.png", ".json")).read_text())
    frame = ["--depth", str(depth), "--fx", str(meta.get("fx", 475.0)), "--model", args.model,
             "--models", str(args.models), "--threshold", str(args.threshold)]
    if "ir" in json.loads((args.models / f"{args.model}.json").read_text())["channels"]:
        frame += ["--ir", str(ir)]

    ours = []
    for _ in range(args.runs):
        # The thesis method (SPEC §8) is the work the peer repeats; the CLI's default is the exact method.
        out = subprocess.run([args.bin, "multigrasp", *frame, "--method", "thesis", "--json",
                              "--save-patches", str(tmp / "patches.npy")],
                             check=True, capture_output=True, text=True)
        result = json.loads(out.stdout)
        ours.append(result["timings_ms"]["inference"])
    patches = np.load(tmp / "patches.npy")
    grid = grid_poses()

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(str(args.models / f"{args.model}.onnx"), opts, providers=["CPUExecutionProvider"])
    best = None
    for batch in (1, 8, 32):
        peer_multigrasp(sess, patches, grid, args.threshold, batch)  # warm-up
        times = []
        for _ in range(args.runs):
            t = time.perf_counter()
            _, grasps = peer_multigrasp(sess, patches, grid, args.threshold, batch)
            times.append((time.perf_counter() - t) * 1e3)
        med = statistics.median(times)
        print(f"onnxruntime {ort.__version__}, {args.threads} threads, batch {batch:>3}: {med:7.1f} ms median")
        if best is None or med < best[1]:
            best = (batch, med)
    ours_med = statistics.median(ours)
    print(f"grasplab (tract) multigrasp: {ours_med:7.1f} ms median over {args.runs} runs, "
          f"{result['patches']} patches, {result['poses_evaluated']} poses, {len(result['grasps'])} grasps")
    print(f"ratio onnxruntime / grasplab: {best[1] / ours_med:.2f} (onnxruntime's best batch: {best[0]})")
    if args.json:
        args.json.write_text(json.dumps({"ours_ms": ours_med, "peer_ms": best[1], "peer_batch": best[0],
                                         "ratio": best[1] / ours_med, "patches": int(len(patches))}, indent=2))


if __name__ == "__main__":
    main()

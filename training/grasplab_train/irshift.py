"""Copy a store with every scene's IR image given another look, to measure how much a Depth-IR model leans on
the look of the IR it learned: `gamma` (an exposure curve of 2.2 and noise of 3 % of the range) or `blur` (a
Gaussian of 2 px, another lens). The depth, labels and noise-free depth stay as they are.

    python -m grasplab_train.irshift --data /tmp/mst2 --out /tmp/mst2-irgamma --look gamma
"""

import argparse
import io
import shutil
import sqlite3
from pathlib import Path

import numpy as np
from PIL import Image, ImageFilter


def shifted(png: bytes, look: str, rng: np.random.Generator) -> bytes:
    """One IR image (8 or 16 bit PNG) with the other look, in its own bit depth."""
    a = np.asarray(Image.open(io.BytesIO(png))).astype(np.float64)
    top = 65535.0 if a.max() > 255 else 255.0
    if look == "gamma":
        a = top * (a / top) ** 2.2 + rng.normal(0, 0.03 * top, a.shape)
    elif top == 255.0:
        a = np.asarray(Image.fromarray(a.astype(np.uint8)).filter(ImageFilter.GaussianBlur(2.0))).astype(np.float64)
    else:
        a = np.asarray(Image.fromarray(a.astype(np.float32), mode="F").filter(ImageFilter.GaussianBlur(2.0)))
    a = np.clip(np.round(a), 0, top).astype(np.uint16 if top > 255 else np.uint8)
    out = io.BytesIO()
    Image.fromarray(a).save(out, format="PNG")
    return out.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path, help="a store's data folder (grasplab.sqlite inside)")
    ap.add_argument("--out", required=True, type=Path, help="the copy's data folder (replaced)")
    ap.add_argument("--look", choices=["gamma", "blur"], required=True)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    shutil.rmtree(args.out, ignore_errors=True)
    shutil.copytree(args.data, args.out)
    db = sqlite3.connect(args.out / "grasplab.sqlite")
    rng = np.random.default_rng(args.seed)
    # The IR the models are served is `ir_raw`; `ir`, the annotator's display copy, is left as it is.
    rows = db.execute("SELECT scene_id, data FROM images WHERE kind = 'ir_raw' ORDER BY scene_id").fetchall()
    for scene, png in rows:
        db.execute("UPDATE images SET data = ? WHERE scene_id = ? AND kind = 'ir_raw'", (shifted(png, args.look, rng), scene))
    db.commit()
    print(f"{args.out}: the IR of {len(rows)} scenes given the {args.look} look")


if __name__ == "__main__":
    main()

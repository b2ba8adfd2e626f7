"""The IR-shift copy of a store changes the served IR only, and in the look asked for."""

import io
import sqlite3

import numpy as np
from PIL import Image

from grasplab_train import irshift


def png(a: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(a).save(out, format="PNG")
    return out.getvalue()


def read(db, kind):
    return np.asarray(Image.open(io.BytesIO(db.execute("SELECT data FROM images WHERE kind = ?", (kind,)).fetchone()[0])))


def test_only_the_served_ir_gets_the_other_look(tmp_path):
    src = tmp_path / "store"
    src.mkdir()
    db = sqlite3.connect(src / "grasplab.sqlite")
    db.execute("CREATE TABLE images (scene_id INTEGER, kind TEXT, data BLOB, PRIMARY KEY (scene_id, kind))")
    ir = np.tile(np.linspace(0, 255, 64).astype(np.uint8), (48, 1))
    ir[20:28, 30:34] = 255
    depth = np.full((48, 64), 700, dtype=np.uint16)
    for kind, a in [("ir_raw", ir), ("ir", ir), ("depth_raw", depth)]:
        db.execute("INSERT INTO images VALUES (1, ?, ?)", (kind, png(a)))
    db.commit()
    db.close()
    for look in ["gamma", "blur"]:
        out = tmp_path / look
        irshift.main(["--data", str(src), "--out", str(out), "--look", look])
        got = sqlite3.connect(out / "grasplab.sqlite")
        assert np.array_equal(read(got, "depth_raw"), depth)
        assert np.array_equal(read(got, "ir"), ir), "the display copy is left"
        served = read(got, "ir_raw").astype(float)
        assert served.shape == ir.shape and not np.array_equal(served, ir)
        if look == "gamma":
            # Mid-tones darken (0.5 ** 2.2 is 0.22), up to the noise.
            assert abs(served[:, 12].mean() - 255 * (ir[0, 12] / 255) ** 2.2) < 6
        else:
            # A blur keeps the mean and softens the bright block's edge.
            assert abs(served.mean() - ir.mean()) < 2 and served[24, 29] > ir[24, 29]

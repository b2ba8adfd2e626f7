"""Fixtures of the Open Inference Protocol tests: a grasplab binary serving on a free loopback
port (role inference unless told otherwise), and a synthetic scene written by `grasplab synth`."""

import json
import os
import pathlib
import subprocess
import time
import urllib.request

import numpy as np
import pytest
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("GRASPLAB_BIN", str(ROOT / "target" / "debug" / "grasplab"))


class Served:
    """A running `grasplab serve`; `url` is http://HOST:PORT."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen(
            [BIN, "serve", "--bind", "127.0.0.1:0", *args],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env={k: v for k, v in os.environ.items() if not k.startswith("GRASPLAB_")},
        )
        line = self.proc.stdout.readline().strip()
        assert line.startswith("grasplab serving http://"), line
        self.url = line.removeprefix("grasplab serving ")
        self.host = self.url.removeprefix("http://")
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(self.url + "/v2/health/ready") as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "not ready after 60 s"
            time.sleep(0.05)

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("oip")


@pytest.fixture(scope="session")
def server(workdir):
    s = Served(["--role", "inference"], cwd=workdir)
    yield s
    s.stop()


@pytest.fixture(scope="session")
def scene(workdir):
    """A synthetic 320×240 bin: PNG bytes, the arrays a robot program holds, and its camera."""
    out = workdir / "scene"
    subprocess.run([BIN, "synth", "--out", str(out), "--scenes", "1", "--width", "320", "--height", "240"],
                   check=True, capture_output=True)
    depth_png = next(out.glob("*.depth.png"))
    name = depth_png.name.removesuffix(".depth.png")
    ir_png = out / f"{name}.ir.png"
    camera = json.loads((out / f"{name}.json").read_text())

    def array(path):
        img = Image.open(path)
        a = np.asarray(img)
        return a.astype(np.uint16) if img.mode in ("I;16", "I") else a.astype(np.uint8)

    return {
        "depth_png": depth_png.read_bytes(),
        "ir_png": ir_png.read_bytes(),
        "depth": array(depth_png),
        "ir": array(ir_png),
        "fx": float(camera["fx"]),
        "depth_scale": float(camera["depth_scale"]),
    }


def post_multipart(url, fields):
    """POSTs multipart/form-data; `fields` maps names to bytes (files) or str."""
    boundary = "grasplab-oip-test-3f9a"
    body = b""
    for name, value in fields.items():
        body += f"--{boundary}\r\n".encode()
        if isinstance(value, bytes):
            body += f'Content-Disposition: form-data; name="{name}"; filename="{name}.png"\r\n\r\n'.encode() + value
        else:
            body += f'Content-Disposition: form-data; name="{name}"\r\n\r\n{value}'.encode()
        body += b"\r\n"
    body += f"--{boundary}--\r\n".encode()
    req = urllib.request.Request(url, data=body, method="POST",
                                 headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read())

#!/usr/bin/env python3
"""What `serve --backend` adds to `/multigrasp`: the same synthetic 640×480 scene posted (multipart)
to a grasplab whose networks run here and to one whose networks run on a second grasplab in
role inference over loopback, alternately; prints the medians and their difference, and checks
the grasps are the same. Standard library only.

    python3 benches/remote_backend.py [--bin target/release/grasplab] [--requests 20]
"""

import argparse
import json
import pathlib
import statistics
import subprocess
import tempfile
import time
import urllib.request

ROOT = pathlib.Path(__file__).resolve().parents[1]


def serve(binary, *args):
    proc = subprocess.Popen([binary, "serve", "--bind", "127.0.0.1:0", "--no-demo", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    url = proc.stdout.readline().strip().removeprefix("grasplab serving ")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "/v2/health/ready") as r:
                if r.status == 200:
                    return proc, url
        except OSError:
            time.sleep(0.05)
    raise SystemExit(f"{url} not ready")


def multipart(fields):
    boundary = "grasplab-bench-b0a7"
    body = b""
    for name, value in fields.items():
        head = f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"'
        if isinstance(value, bytes):
            body += f'{head}; filename="{name}.png"\r\n\r\n'.encode() + value + b"\r\n"
        else:
            body += f"{head}\r\n\r\n{value}\r\n".encode()
    return f"multipart/form-data; boundary={boundary}", body + f"--{boundary}--\r\n".encode()


def post(url, ct, body):
    started = time.perf_counter()
    req = urllib.request.Request(url + "/multigrasp", data=body, method="POST", headers={"Content-Type": ct})
    with urllib.request.urlopen(req) as r:
        answer = json.loads(r.read())
    return time.perf_counter() - started, answer["grasps"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=str(ROOT / "target" / "release" / "grasplab"))
    ap.add_argument("--requests", type=int, default=20)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([a.bin, "synth", "--out", tmp, "--scenes", "1", "--seed", "2017"], check=True, capture_output=True)
        name = next(pathlib.Path(tmp).glob("*.depth.png")).name.removesuffix(".depth.png")
        camera = json.loads((pathlib.Path(tmp) / f"{name}.json").read_text())
        ct, body = multipart({
            "depth": (pathlib.Path(tmp) / f"{name}.depth.png").read_bytes(),
            "ir": (pathlib.Path(tmp) / f"{name}.ir.png").read_bytes(),
            "fx": repr(camera["fx"]), "depth_scale": repr(camera["depth_scale"]),
        })
        backend, backend_url = serve(a.bin, "--role", "inference")
        local, local_url = serve(a.bin, "--role", "inference")
        remote, remote_url = serve(a.bin, "--role", "inference", "--backend", backend_url)
        try:
            times = {"local": [], "remote": []}
            grasps = {}
            for i in range(a.requests + 2):
                for kind, url in (("local", local_url), ("remote", remote_url)):
                    t, g = post(url, ct, body)
                    if i >= 2:  # two warm-up rounds
                        times[kind].append(t * 1000)
                    grasps[kind] = g
            assert grasps["local"] == grasps["remote"], "remote grasps differ from local"
            lo, re = statistics.median(times["local"]), statistics.median(times["remote"])
            print(f"{len(grasps['local'])} grasps, the same both ways; {a.requests} requests each")
            print(f"local  /multigrasp p50 {lo:.1f} ms (min {min(times['local']):.1f})")
            print(f"remote /multigrasp p50 {re:.1f} ms (min {min(times['remote']):.1f})")
            print(f"added by the backend: {re - lo:.1f} ms at the median")
        finally:
            for p in (backend, local, remote):
                p.terminate()
                p.wait()


if __name__ == "__main__":
    main()

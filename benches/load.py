"""A bounded load test of a running grasplab server: concurrent clients mixing /classify and /multigrasp.

Standard library only. Renders one synthetic scene with the grasplab binary, then each client loops
for --seconds: with probability --multigrasp-share a full 640x480 /multigrasp, else a /classify of
--poses random poses. Reports, per endpoint, the count by status, p50/p90/p99 latency and throughput;
and the server's peak RSS if --pid is given. Any status other than 200 and 503 (with Retry-After) is
an error and makes the exit status 1.

    target/release/grasplab serve --no-demo --data /tmp/load-data &
    python3 benches/load.py --clients 16 --seconds 60 --pid $!
"""

import argparse
import json
import random
import statistics
import subprocess
import tempfile
import threading
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def multipart(fields):
    boundary = uuid.uuid4().hex
    body = bytearray()
    for name, value in fields:
        body += f"--{boundary}\r\n".encode()
        fn = f'; filename="{name}.png"' if isinstance(value, bytes) else ""
        body += f'Content-Disposition: form-data; name="{name}"{fn}\r\n\r\n'.encode()
        body += value if isinstance(value, bytes) else str(value).encode()
        body += b"\r\n"
    body += f"--{boundary}--\r\n".encode()
    return f"multipart/form-data; boundary={boundary}", bytes(body)


def post(url, fields, timeout):
    ctype, body = multipart(fields)
    req = urllib.request.Request(url, data=body, headers={"Content-Type": ctype}, method="POST")
    t = time.perf_counter()
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            r.read()
            return r.status, (time.perf_counter() - t) * 1e3, None
    except urllib.error.HTTPError as e:
        e.read()
        return e.code, (time.perf_counter() - t) * 1e3, e.headers.get("Retry-After")
    except Exception as e:  # connection refused, reset, timeout: all count as errors
        return f"error: {type(e).__name__}", (time.perf_counter() - t) * 1e3, None


def rss_mib(pid):
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def pct(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=60)
    ap.add_argument("--multigrasp-share", type=float, default=0.5)
    ap.add_argument("--poses", type=int, default=900)
    ap.add_argument("--bin", default=str(ROOT / "target" / "release" / "grasplab"))
    ap.add_argument("--pid", type=int, help="server pid, to sample its memory")
    ap.add_argument("--timeout", type=float, default=60)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="grasplab-load-"))
    subprocess.run([args.bin, "synth", "--out", str(tmp), "--scenes", "1", "--seed", "7"], check=True, capture_output=True)
    depth = (tmp / "scene-0001.depth.png").read_bytes()
    ir = (tmp / "scene-0001.ir.png").read_bytes()

    results = {"classify": [], "multigrasp": []}
    lock = threading.Lock()
    deadline = time.time() + args.seconds
    memory = []

    def client(seed):
        rnd = random.Random(seed)
        while time.time() < deadline:
            if rnd.random() < args.multigrasp_share:
                kind, fields = "multigrasp", [("depth", depth), ("ir", ir)]
            else:
                poses = [{"x": rnd.uniform(0, 639), "y": rnd.uniform(0, 479), "theta": rnd.uniform(0, 3.14)}
                         for _ in range(args.poses)]
                kind, fields = "classify", [("depth", depth), ("ir", ir), ("poses", json.dumps(poses))]
            status, ms, retry = post(f"{args.url}/{kind}", fields, args.timeout)
            with lock:
                results[kind].append((status, ms, retry))
            if status == 503:
                time.sleep(float(retry or 1) * rnd.uniform(0.1, 0.5))

    def sampler():
        while time.time() < deadline:
            if args.pid and (m := rss_mib(args.pid)) is not None:
                memory.append(m)
            time.sleep(1)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(args.clients)] + [threading.Thread(target=sampler)]
    started = time.time()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.time() - started

    report, bad = {}, 0
    for kind, rs in results.items():
        ok = [ms for s, ms, _ in rs if s == 200]
        by_status = {}
        for s, _, retry in rs:
            by_status[str(s)] = by_status.get(str(s), 0) + 1
            if s not in (200, 503) or (s == 503 and retry is None):
                bad += 1
        report[kind] = {
            "requests": len(rs), "by_status": by_status, "ok_per_s": len(ok) / elapsed,
            "p50_ms": pct(ok, 0.5), "p90_ms": pct(ok, 0.9), "p99_ms": pct(ok, 0.99),
        }
        print(f"{kind:>10}: {len(rs)} requests {by_status}, {len(ok) / elapsed:.2f} ok/s, "
              f"p50 {pct(ok, 0.5):.0f} ms, p90 {pct(ok, 0.9):.0f} ms, p99 {pct(ok, 0.99):.0f} ms")
    if memory:
        report["rss_mib"] = {"first": memory[0], "max": max(memory), "last": memory[-1],
                             "median": statistics.median(memory)}
        print(f"server RSS: first {memory[0]:.0f} MiB, max {max(memory):.0f} MiB, last {memory[-1]:.0f} MiB")
    print(f"{args.clients} clients for {elapsed:.0f} s; unexpected answers: {bad}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()

#!/usr/bin/env bash
# Measures upload-to-ready for one 640×480 synthetic scene against a release server on loopback.
# Usage: benches/upload_to_ready.sh   (builds nothing; run `cargo build --release` first)
set -euo pipefail
bin=target/release/grasplab
tmp=$(mktemp -d)
trap 'kill $pid 2>/dev/null || true; rm -rf "$tmp"' EXIT
$bin synth --out "$tmp/scenes" --scenes 1 --seed 42 >/dev/null
$bin serve --no-demo --data "$tmp/data" --bind 127.0.0.1:18181 >"$tmp/log" 2>&1 &
pid=$!
until curl -sf http://127.0.0.1:18181/readyz >/dev/null; do sleep 0.1; done
for run in 1 2 3 4 5; do
    t0=$(date +%s.%N)
    id=$(curl -sf -o "$tmp/resp" -w "%{time_total}" -F depth=@"$tmp/scenes/scene-0001.depth.png" -F ir=@"$tmp/scenes/scene-0001.ir.png" \
        -F rgb=@"$tmp/scenes/scene-0001.rgb.png" http://127.0.0.1:18181/api/scenes >"$tmp/t"; sed -E "s/.*\"id\":([0-9]+).*/\1/" "$tmp/resp")
    t1=$(date +%s.%N)
    until curl -sf "http://127.0.0.1:18181/api/scenes/$id" | grep -q '"ground_truth":"ready"'; do sleep 0.005; done
    t2=$(date +%s.%N)
    python3 -c "print(f'run $run: 201 after {($t1-$t0)*1e3:.0f} ms, ready after {($t2-$t0)*1e3:.0f} ms')"
done

#!/usr/bin/env bash
# The training exports and evaluation stores of the README's model figures, made on a fresh machine in one
# command, and the shipped Depth-IR's measure on all of them (README, "What they achieve"; the commands are
# training/README.md's, in the import order that sets each store's scene ids and so its pose draws).
#
#   training/stores.sh exports          # wds9 wds12 wds13 wdsF wdsL: the shipped Depth-IR's data and the leaning export
#   training/stores.sh stores           # the 12 stores of the README's table that the tried runs are compared on
#   training/stores.sh eval MODELS TAG  # grasp-ir-depth from MODELS (a folder) on each store → $ROOT/eval/TAG-S.json,
#                                       # pybullet's per-pose files → $ROOT/pj/TAG-S.jsonl, and the summary table
#                                       # (AGAINST=TAG2: beside another model's reports, with the differences)
#
# ROOT (default /tmp) holds everything; a store or export already there is kept. Run from anywhere; it needs
# target/release/grasplab and training/.venv. About 20 min for exports, 15 for stores, 4 for an eval on 2 cores.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="$here/../target/release/grasplab"
py="$here/.venv/bin/python"
R="${ROOT:-/tmp}"
MODEL="${MODEL:-grasp-ir-depth}"  # MODEL=grasp-depth TARGET=0.85 for the Depth
export PYTHONPATH="$here${PYTHONPATH:+:$PYTHONPATH}"

worlds="classic links frames rods cylinders rings fins brackets mixed"
foreign="f-pegs f-cups f-angles f-balls f-heap"
bullet="b-random b-blocks b-heap"
# The six pybullet draws, in one order for every model (grasplab_train.paired and .agree pair files by it).
pybullet_stores="bst3 bst bst2 mst3 mst mst2"
stores="west west-m16 west-c47 west-cm47 west-L fst $pybullet_stores"

# synth OUT ARGS… then import into STORE under FOLDER, unless STORE exists.
synth_store() {
    local store="$1" folder="$2"
    shift 2
    [ -e "$R/$store" ] && { echo "kept $R/$store"; return; }
    "$bin" synth --out "$R/scn-$store" "$@"
    "$bin" import "$R/scn-$store" --data "$R/$store" --folder "$folder"
}

# An export from a store, unless it exists.
export_from() {
    local store="$1" out="$2"
    shift 2
    [ -e "$R/$out" ] && { echo "kept $R/$out"; return; }
    "$bin" dataset --data "$R/$store" --out "$R/$out" "$@"
}

exports() {
    synth_store wstf worlds --scenes 300 --seed 6
    export_from wstf wds9 --seed 6 --exclude-folder rings
    synth_store wsto worlds --scenes 300 --seed 12 --sensor matched
    export_from wsto wds12 --seed 12 --exclude-folder rings
    synth_store wstc clutter --scenes 200 --seed 13 --family clutter --sensor both
    export_from wstc wds13 --seed 13
    if [ ! -e "$R/wstF" ]; then
        "$py" -m grasplab_train.foreign --out "$R/ftr1" --scenes 150 --seed 9401
        "$py" -m grasplab_train.foreign --out "$R/ftr2" --scenes 150 --seed 9402
        "$bin" import "$R/ftr1" --data "$R/wstF" --folder foreign
        "$bin" import "$R/ftr2" --data "$R/wstF" --folder foreign
    fi
    export_from wstF wdsF --seed 94 --unlabelled
    synth_store wstL leaning --scenes 200 --seed 31 --family leaning --sensor both
    export_from wstL wdsL --seed 31
}

# One store from several renders, each imported in the order given, unless the store exists.
stores() {
    local f
    if [ ! -e "$R/west" ]; then
        for f in $worlds; do
            "$bin" synth --out "$R/weval/$f" --scenes 6 --seed 4242 --family "$f" --holes speckle --edges sharp
            "$bin" import "$R/weval/$f" --data "$R/west" --folder eval
        done
    fi
    if [ ! -e "$R/west-m16" ]; then
        for f in $worlds; do
            "$bin" synth --out "$R/wm16/$f" --scenes 16 --seed 4343 --family "$f" --sensor matched
            "$bin" import "$R/wm16/$f" --data "$R/west-m16" --folder eval
        done
    fi
    synth_store west-c47 eval-clutter --scenes 48 --seed 4747 --family clutter
    synth_store west-cm47 eval-clutter --scenes 48 --seed 4747 --family clutter --sensor matched
    synth_store west-L eval-leaning --scenes 48 --seed 4848 --family leaning --sensor both
    if [ ! -e "$R/fst" ]; then
        for f in $foreign; do
            "$py" -m grasplab_train.foreign --out "$R/fscn/$f" --scenes 8 --seed 9100 --family "$f"
            "$bin" import "$R/fscn/$f" --data "$R/fst" --folder foreign
        done
    fi
    if [ ! -e "$R/bst" ]; then
        for f in $bullet; do
            "$py" -m grasplab_train.bullet --out "$R/bscn/$f" --scenes 8 --seed 9700 --family "$f"
            "$bin" import "$R/bscn/$f" --data "$R/bst" --folder bullet
        done
    fi
    if [ ! -e "$R/bst2" ]; then
        "$py" -m grasplab_train.bullet --out "$R/bscn2" --scenes 24 --seed 9800
        "$bin" import "$R/bscn2" --data "$R/bst2" --folder bullet
    fi
    if [ ! -e "$R/mst" ]; then
        for f in $bullet; do
            "$py" -m grasplab_train.bullet --out "$R/mscn/$f" --scenes 8 --seed 9900 --family "$f" --sensor matched
            "$bin" import "$R/mscn/$f" --data "$R/mst" --folder bullet-matched
        done
    fi
    if [ ! -e "$R/mst2" ]; then
        "$py" -m grasplab_train.bullet --out "$R/mscn2" --scenes 24 --seed 9950 --sensor matched
        "$bin" import "$R/mscn2" --data "$R/mst2" --folder bullet-matched
    fi
    if [ ! -e "$R/bst3" ] || [ ! -e "$R/mst3" ]; then
        rm -rf "$R/bst3" "$R/mst3"
        for f in $bullet; do
            "$py" -m grasplab_train.bullet --out "$R/bscn3/$f" --scenes 16 --seed 9600 --family "$f"
            "$bin" import "$R/bscn3/$f" --data "$R/bst3" --folder bullet
            "$py" -m grasplab_train.bullet --out "$R/mscn3/$f" --scenes 16 --seed 9650 --family "$f" --sensor matched
            "$bin" import "$R/mscn3/$f" --data "$R/mst3" --folder bullet-matched
        done
    fi
}

evaluate() {
    local models="$1" tag="$2" s extra
    mkdir -p "$R/eval" "$R/pj"
    for s in $stores; do
        extra=()
        case " $pybullet_stores " in *" $s "*) extra=(--poses-json "$R/pj/$tag-$s.jsonl") ;; esac
        "$bin" eval --data "$R/$s" --models "$models" --model "$MODEL" --all --no-tables \
            --json "$R/eval/$tag-$s.json" "${extra[@]}" > "$R/eval/$tag-$s.txt"
    done
    "$py" -m grasplab_train.summary --tag "$tag" --dir "$R/eval" --stores $stores --average $pybullet_stores \
        --target "${TARGET:-0.9}" ${AGAINST:+--against "$AGAINST"}
}

case "${1:-}" in
    exports) exports ;;
    stores) stores ;;
    eval) [ $# -eq 3 ] || { echo "usage: $0 eval MODELS_DIR TAG" >&2; exit 2; }; evaluate "$2" "$3" ;;
    *) echo "usage: $0 exports | stores | eval MODELS_DIR TAG" >&2; exit 2 ;;
esac

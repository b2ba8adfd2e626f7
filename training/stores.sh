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

# STORE FOLDER SCN RENDER…: RENDER --out $R/SCN, imported into STORE under FOLDER, unless STORE exists.
render_store() {
    local store="$1" folder="$2" scn="$R/$3"
    shift 3
    [ -e "$R/$store" ] && { echo "kept $R/$store"; return; }
    "$@" --out "$scn"
    "$bin" import "$scn" --data "$R/$store" --folder "$folder"
}

# STORE FOLDER SCN "FAMILIES" RENDER…: each family rendered by RENDER --family F into $R/SCN/F and imported
# into STORE under FOLDER, in the order given (it sets the scene ids), unless STORE exists.
family_store() {
    local store="$1" folder="$2" scn="$R/$3" families="$4" f
    shift 4
    [ -e "$R/$store" ] && { echo "kept $R/$store"; return; }
    for f in $families; do
        "$@" --out "$scn/$f" --family "$f"
        "$bin" import "$scn/$f" --data "$R/$store" --folder "$folder"
    done
}

# STORE FOLDER SYNTH_ARGS…: a synth render into $R/scn-STORE, imported, unless STORE exists.
synth_store() {
    local store="$1" folder="$2"
    shift 2
    render_store "$store" "$folder" "scn-$store" "$bin" synth "$@"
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

# The comparison stores, each render imported in the order given, unless the store exists.
stores() {
    local f
    family_store west eval weval "$worlds" "$bin" synth --scenes 6 --seed 4242 --holes speckle --edges sharp
    family_store west-m16 eval wm16 "$worlds" "$bin" synth --scenes 16 --seed 4343 --sensor matched
    synth_store west-c47 eval-clutter --scenes 48 --seed 4747 --family clutter
    synth_store west-cm47 eval-clutter --scenes 48 --seed 4747 --family clutter --sensor matched
    synth_store west-L eval-leaning --scenes 48 --seed 4848 --family leaning --sensor both
    family_store fst foreign fscn "$foreign" "$py" -m grasplab_train.foreign --scenes 8 --seed 9100
    family_store bst bullet bscn "$bullet" "$py" -m grasplab_train.bullet --scenes 8 --seed 9700
    render_store bst2 bullet bscn2 "$py" -m grasplab_train.bullet --scenes 24 --seed 9800
    family_store mst bullet-matched mscn "$bullet" "$py" -m grasplab_train.bullet --scenes 8 --seed 9900 --sensor matched
    render_store mst2 bullet-matched mscn2 "$py" -m grasplab_train.bullet --scenes 24 --seed 9950 --sensor matched
    # The rules' and the matcher's 9600/9650 draws alternate family by family, so they are made together.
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

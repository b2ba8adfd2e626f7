//! `grasplab import` by family, `grasplab dataset`'s folder selection (leave one family out)
//! and `grasplab eval`'s balanced accuracy per family, end to end through the binary.

use std::path::Path;
use std::process::Command;

fn grasplab(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_grasplab")).args(args).output().unwrap();
    assert!(out.status.success(), "grasplab {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn index(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap()).unwrap()
}

/// The data of a `.npy` file (after its header).
fn npy_body(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[10 + header..].to_vec()
}

fn scenes(index: &serde_json::Value, split: &str) -> Vec<i64> {
    index[split]["scenes"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect()
}

#[test]
fn families_import_into_folders_and_one_can_be_left_out() {
    let dir = tempfile::tempdir().unwrap();
    let (synth, store) = (dir.path().join("scenes"), dir.path().join("store"));
    let p = |p: &Path| p.to_str().unwrap().to_string();
    grasplab(&["synth", "--out", &p(&synth), "--scenes", "4", "--seed", "3", "--width", "320", "--height", "240"]);
    // The family field of the domain-randomised generator (issue #13), written by hand here.
    for (i, family) in ["links", "rings", "links", "rings"].iter().enumerate() {
        let meta = synth.join(format!("scene-{:04}.json", i + 1));
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
        v["family"] = serde_json::json!(family);
        std::fs::write(&meta, v.to_string()).unwrap();
    }
    let out = grasplab(&["import", &p(&synth), "--data", &p(&store), "--folder", "synth"]);
    let ids: Vec<i64> = out
        .lines()
        .map(|l| l.split(" as scene ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(ids.len(), 4, "{out}");
    let links = [ids[0], ids[2]];
    let tree = grasplab::store::Store::open_dir(&store).unwrap().scenes().unwrap();
    for s in &tree {
        let family = if links.contains(&s.id) { "links" } else { "rings" };
        assert_eq!(s.folder, format!("synth/{family}"), "scene {}", s.id);
    }

    let (all, lofo) = (dir.path().join("all"), dir.path().join("lofo"));
    let common = ["--data", &p(&store), "--val-fraction", "0.5", "--max-poses", "16", "--background", "2"];
    grasplab(&[&["dataset", "--out", &p(&all)][..], &common].concat());
    grasplab(&[&["dataset", "--out", &p(&lofo), "--exclude-folder", "links"][..], &common].concat());
    let (all, lofo_index) = (index(&all), index(&lofo));
    let kept: Vec<i64> = [scenes(&lofo_index, "train"), scenes(&lofo_index, "val")].concat();
    assert!(!kept.is_empty() && kept.iter().all(|i| !links.contains(i)), "{kept:?}");
    // The split is drawn before the selection: each kept scene stays on its side.
    for i in &kept {
        assert_eq!(scenes(&all, "val").contains(i), scenes(&lofo_index, "val").contains(i), "scene {i}");
    }
    assert_eq!(lofo_index["label_rule"], "exact");
    assert_eq!(lofo_index["selection"]["exclude"][0], "links");
    // Deterministic: the same flags give the same files.
    let again = dir.path().join("again");
    grasplab(&[&["dataset", "--out", &p(&again), "--exclude-folder", "links"][..], &common].concat());
    for f in [
        "train/poses.npy",
        "train/pose_success.npy",
        "train/pose_kind.npy",
        "train/pose_robustness.npy",
        "val/patches.npy",
    ] {
        assert_eq!(std::fs::read(lofo.join(f)).unwrap(), std::fs::read(again.join(f)).unwrap(), "{f}");
    }
    // Each pose's exact robustness is in [0, 1] and above 0 where (and only where) it is positive.
    let every = dir.path().join("all");
    let success: Vec<u8> =
        ["train", "val"].iter().flat_map(|s| npy_body(&every.join(s).join("pose_success.npy"))).collect();
    let robust: Vec<f32> = ["train", "val"]
        .iter()
        .flat_map(|s| npy_body(&every.join(s).join("pose_robustness.npy")))
        .collect::<Vec<u8>>()
        .chunks(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(robust.len(), success.len());
    assert!(robust.iter().all(|r| (0.0..=1.0).contains(r)));
    // Poses are stored as f32, so one on the tolerance's very edge may fall either side.
    let disagree = robust.iter().zip(&success).filter(|(r, s)| (**r > 0.0) != (**s == 1)).count();
    assert!(disagree * 1000 <= success.len(), "{disagree} of {}", success.len());
    assert!(robust.iter().any(|&r| r >= 0.5) && robust.iter().any(|&r| r > 0.0 && r < 0.5), "{} poses", robust.len());
    // --folders keeps only the named family; a selection of nothing is an error.
    let only = dir.path().join("only");
    grasplab(&[&["dataset", "--out", &p(&only), "--folders", "links"][..], &common].concat());
    let only = index(&only);
    assert!([scenes(&only, "train"), scenes(&only, "val")].concat().iter().all(|i| links.contains(i)));
    // eval: the balanced accuracy per family, half positives, half the negatives near one.
    let (json, models) = (dir.path().join("eval.json"), Path::new(env!("CARGO_MANIFEST_DIR")).join("models"));
    let common = ["--data", &p(&store), "--models", &p(&models), "--model", "grasp-depth", "--all"];
    let args = ["--balanced-poses", "40", "--json", &p(&json), "--exclude-folder", "rings", "--per-scene"];
    let out = grasplab(&[&["eval"][..], &common, &args].concat());
    assert!(out.contains("Balanced accuracy") && out.contains("| synth/links | 2 | 80 |"), "{out}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = report["balanced"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "rings left out: {rows:?}");
    for c in rows[0]["counts"].as_array().unwrap() {
        let n = |k: &str| c[k].as_u64().unwrap();
        assert_eq!((n("tp") + n("fn_"), n("tn") + n("fp")), (40, 40), "{c}");
        assert!(n("hard") >= 20, "{c}");
    }
    assert_eq!(rows[0]["counts"][1]["threshold"], 0.9);
    // Each scene's counts at 0.5 add up to its folder's, and a table of them is printed.
    let scenes_of = rows[0]["per_scene"].as_array().unwrap();
    assert_eq!(scenes_of.len(), 2, "{scenes_of:?}");
    for k in ["tp", "fn_", "tn", "fp", "hard", "hard_tn"] {
        let sum: u64 = scenes_of.iter().map(|s| s["counts"][k].as_u64().unwrap()).sum();
        assert_eq!(sum, rows[0]["counts"][0][k].as_u64().unwrap(), "{k}");
    }
    assert!(out.contains("per scene, worst first") && out.contains("| synth/links | "), "{out}");
    let interval = rows[0]["interval"].as_array().unwrap();
    let ba = |c: &serde_json::Value| {
        let n = |k: &str| c[k].as_f64().unwrap();
        (n("tp") / (n("tp") + n("fn_")) + n("tn") / (n("tn") + n("fp"))) / 2.0
    };
    let (lo, hi) = (interval[0].as_f64().unwrap(), interval[1].as_f64().unwrap());
    let scene_ba: Vec<f64> = scenes_of.iter().map(|s| ba(&s["counts"])).collect();
    assert!(lo <= ba(&rows[0]["counts"][0]) && ba(&rows[0]["counts"][0]) <= hi, "{interval:?}");
    assert!(scene_ba.iter().all(|b| lo <= b + 1e-9 && b - 1e-9 <= hi), "{interval:?} {scene_ba:?}");
    // Exact geometry as a classifier is judged on the tables' own poses, with their truth.
    assert!(out.contains("| exact geometry |"), "{out}");
    let n = |c: &serde_json::Value, k: &str| c[k].as_u64().unwrap();
    for (k, table) in ["positive", "negative"].iter().enumerate() {
        let (e, model) = (&report["exact"][k], &report[*table][0]);
        assert_eq!(n(e, "tp") + n(e, "fn_"), n(model, "tp") + n(model, "fn_"), "{table}: {e}");
        assert_eq!(n(e, "tn") + n(e, "fp"), n(model, "tn") + n(model, "fp"), "{table}: {e}");
    }
    // Exact robustness as the score: the same poses, fewer positives the higher the threshold.
    assert!(out.contains("| exact robustness ≥ 0.9 |"), "{out}");
    for k in 0..2 {
        let rows = report["robust"][k].as_array().unwrap();
        let total = |c: &serde_json::Value| ["tp", "fp", "tn", "fn_"].map(|f| n(c, f)).iter().sum::<u64>();
        assert!(rows.iter().all(|c| total(c) == total(&report["exact"][k])), "{rows:?}");
        let passed: Vec<u64> = rows.iter().map(|c| n(c, "tp") + n(c, "fp")).collect();
        assert!(passed.windows(2).all(|w| w[0] >= w[1]), "{passed:?}");
        assert!(passed[0] <= n(&report["exact"][k], "tp") + n(&report["exact"][k], "fp"));
    }
    let counted: u64 = (0..2).flat_map(|k| ["tp", "fp", "tn", "fn_"].map(|c| n(&report["exact"][k], c))).sum();
    assert!(counted > 0, "{}", report["exact"]);
    // The tables as served: one patch per label, at most 64 grid positions of it with all 18 angles.
    let served = &report["served"];
    assert!(out.contains("The same tables as served"), "{out}");
    let patches = served["patches"].as_array().unwrap();
    let count = |v: &serde_json::Value, k: usize| v["patches"][k].as_u64().unwrap();
    assert_eq!((count(served, 0) * 10, count(served, 1)), (count(&report, 0), count(&report, 1)), "{served}");
    assert!(count(served, 0) + count(served, 1) > 0);
    for (table, k) in [("positive", 0), ("negative", 1)] {
        let poses: u64 = ["tp", "fp", "tn", "fn_"].map(|c| n(&served[table][0], c)).iter().sum();
        assert!(poses <= patches[k].as_u64().unwrap() * 64 * 18, "{table}: {served}");
    }
    let out = grasplab(&[&["eval"][..], &common, &["--balanced-poses", "10"]].concat());
    for folder in ["synth/links", "synth/rings", "all"] {
        assert!(out.contains(&format!("| {folder} | 2 |")) || folder == "all" && out.contains("| all | 4 |"), "{out}");
    }

    let none = Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args(["dataset", "--data", &p(&store), "--out", &p(&dir.path().join("none")), "--folders", "fins"])
        .output()
        .unwrap();
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("selected folders"));
}

/// A store (`DIR/store`, folder `other`) of `scenes` small synth scenes of `seed`, imported with the
/// labels of the scenes numbered in `unlabelled` removed: as another renderer's scenes come.
fn store_without_some_labels(
    dir: &Path,
    scenes: usize,
    seed: u64,
    unlabelled: std::ops::RangeInclusive<usize>,
) -> std::path::PathBuf {
    let (synth, store) = (dir.join("scenes"), dir.join("store"));
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let (n, seed) = (scenes.to_string(), seed.to_string());
    grasplab(&["synth", "--out", &p(&synth), "--scenes", &n, "--seed", &seed, "--width", "320", "--height", "240"]);
    for i in unlabelled {
        std::fs::remove_file(synth.join(format!("scene-{i:04}.labels.json"))).unwrap();
    }
    grasplab(&["import", &p(&synth), "--data", &p(&store), "--folder", "other"]);
    store
}

/// `grasplab eval` of the shipped Depth on every scene of two small synth scenes imported
/// without labels (`DIR/store`), as its first arguments.
fn eval_unlabelled(dir: &Path) -> Vec<String> {
    let store = store_without_some_labels(dir, 2, 8, 1..=2);
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let p = |p: &Path| p.to_str().unwrap().to_string();
    ["eval", "--data", &p(&store), "--models", &p(&models), "--model", "grasp-depth", "--all"]
        .map(String::from)
        .to_vec()
}

#[test]
fn eval_measures_unlabelled_scenes_by_their_noise_free_depth() {
    // Another renderer's scenes may come without labels: the exact-geometry measures need only the
    // noise-free depth, the thesis's tables need labels.
    let dir = tempfile::tempdir().unwrap();
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let common = eval_unlabelled(dir.path());
    let common: Vec<&str> = common.iter().map(String::as_str).collect();
    let out = grasplab(&[&common[..], &["--no-tables", "--balanced-poses", "10"]].concat());
    assert!(out.contains("| all | 2 | 20 |"), "{out}");
    // Detection: the default method's grasps, each judged, are what its row counts.
    let (lines, json) = (dir.path().join("grasps.jsonl"), dir.path().join("report.json"));
    let flags =
        ["--no-tables", "--balanced-poses", "0", "--multigrasp", "--grasps-json", &p(&lines), "--json", &p(&json)];
    grasplab(&[&common[..], &flags].concat());
    let scenes: Vec<serde_json::Value> =
        std::fs::read_to_string(&lines).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(scenes.len(), 2, "{scenes:?}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let row = report["detection"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"].as_str().unwrap().starts_with("exact (default)"));
    let row = row.expect("the default method's row");
    let grasps: Vec<&serde_json::Value> = scenes.iter().flat_map(|s| s["grasps"].as_array().unwrap()).collect();
    let correct = grasps.iter().filter(|g| g["correct"].as_bool().unwrap()).count();
    assert!(!grasps.is_empty() && grasps.iter().all(|g| g["score"].is_number()), "{grasps:?}");
    assert!(correct > 0, "none of {} correct", grasps.len());
    assert_eq!(
        (grasps.len() as u64, correct as u64),
        (row["returned"].as_u64().unwrap(), row["correct"].as_u64().unwrap())
    );
    let best: u64 = scenes.iter().map(|s| s["grasps"][0]["correct"].as_bool().map_or(0, u64::from)).sum();
    assert_eq!(best, row["at_k"][0][0].as_u64().unwrap(), "P@1 counts each scene's first grasp");
    // Without --no-tables the tables, having no labels, are skipped and said to be.
    let skipped = Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args([&common[..], &["--balanced-poses", "10"]].concat())
        .output()
        .unwrap();
    assert!(skipped.status.success(), "{skipped:?}");
    assert!(String::from_utf8_lossy(&skipped.stderr).contains("tables are skipped"), "{skipped:?}");
    assert!(String::from_utf8_lossy(&skipped.stdout).contains("| all | 2 | 20 |"), "{skipped:?}");
    assert!(!String::from_utf8_lossy(&skipped.stdout).contains("Table 3.1"), "{skipped:?}");
    // The validation split holds labelled scenes only: without --all an error that names it.
    let split = Command::new(env!("CARGO_BIN_EXE_grasplab")).args(&common[..common.len() - 1]).output().unwrap();
    assert!(!split.status.success());
    assert!(String::from_utf8_lossy(&split.stderr).contains("--all"), "{split:?}");
}

#[test]
fn eval_writes_each_pose_it_measures_and_scores_them_on_the_noise_free_depth_when_asked() {
    // `--poses-json` gives every pose behind the balanced accuracy, judged; `--noise-free-depth`
    // scores the same poses on the noise-free depth, which tells what the sensor costs.
    let dir = tempfile::tempdir().unwrap();
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let common = eval_unlabelled(dir.path());
    let common: Vec<&str> = common.iter().map(String::as_str).collect();
    let run = |name: &str, extra: &[&str]| {
        let (lines, json) = (dir.path().join(format!("{name}.jsonl")), dir.path().join(format!("{name}.json")));
        let flags = ["--no-tables", "--balanced-poses", "10", "--poses-json", &p(&lines), "--json", &p(&json)];
        grasplab(&[&common[..], &flags, extra].concat());
        let scenes: Vec<serde_json::Value> =
            std::fs::read_to_string(&lines).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(report["noise_free_depth"], extra.contains(&"--noise-free-depth"), "the report says which depth");
        let all = report["balanced"].as_array().unwrap().iter().find(|r| r["folder"] == "all").cloned();
        (scenes, all.unwrap_or_else(|| report["balanced"][0].clone()))
    };
    let (sensor, row) = run("sensor", &[]);
    let (clean, clean_row) = run("clean", &["--noise-free-depth"]);
    assert_eq!(sensor.len(), 2, "{sensor:?}");
    let poses = |scenes: &[serde_json::Value]| -> Vec<serde_json::Value> {
        scenes.iter().flat_map(|s| s["poses"].as_array().unwrap().clone()).collect()
    };
    let (a, b) = (poses(&sensor), poses(&clean));
    assert_eq!(a.len(), 20);
    // The lines are what the row counts: its positives, and those scored at 0.5 or more.
    let counts = &row["counts"][0];
    let n = |k: &str| counts[k].as_u64().unwrap();
    let positives: Vec<&serde_json::Value> = a.iter().filter(|q| q["positive"].as_bool().unwrap()).collect();
    assert_eq!(positives.len() as u64, n("tp") + n("fn_"), "{row}");
    let tp = positives.iter().filter(|q| q["score"].as_f64().unwrap() >= 0.5).count() as u64;
    assert_eq!(tp, n("tp"));
    // Its ROC area is the chance that a positive of the lines outscores a negative, ties half.
    let score = |q: &serde_json::Value| q["score"].as_f64().unwrap();
    let negatives: Vec<&serde_json::Value> = a.iter().filter(|q| !q["positive"].as_bool().unwrap()).collect();
    let wins: f64 = positives
        .iter()
        .flat_map(|p| negatives.iter().map(move |q| (score(p), score(q))))
        .map(|(p, q)| {
            if p > q {
                1.0
            } else if p == q {
                0.5
            } else {
                0.0
            }
        })
        .sum();
    let area = wins / (positives.len() * negatives.len()) as f64;
    assert!((row["roc_area"].as_f64().unwrap() - area).abs() < 1e-9, "{} against {area}", row["roc_area"]);
    for q in &a {
        let r = q["robustness"].as_f64().unwrap();
        assert!(if q["positive"].as_bool().unwrap() { r > 0.0 && r <= 1.0 } else { r == 0.0 }, "{q}");
    }
    // The same poses, drawn by the noise-free depth either way, but scored on another depth.
    let key =
        |q: &serde_json::Value| (q["x"].to_string(), q["y"].to_string(), q["theta"].to_string(), q["positive"].clone());
    assert_eq!(a.iter().map(key).collect::<Vec<_>>(), b.iter().map(key).collect::<Vec<_>>());
    assert!(a.iter().zip(&b).any(|(x, y)| x["score"] != y["score"]), "the scores did not change");
    assert_ne!(row["counts"], clean_row["counts"]);
    // A positive has a reading at its centre on the noise-free depth.
    assert!(b.iter().all(|q| !q["unread"].as_bool().unwrap()));
    // The thesis's tables cut their patches from the sensor depth: the flag needs --no-tables.
    let refused = Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args([&common[..], &["--noise-free-depth"]].concat())
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--no-tables"), "{refused:?}");
}

#[test]
fn dataset_exports_unlabelled_scenes_by_exact_geometry_only_when_asked() {
    // Another renderer's scenes come without labels: with --unlabelled their background and
    // centred patches join the export (classed by the noise-free depth), without it they stay out.
    let dir = tempfile::tempdir().unwrap();
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let store = store_without_some_labels(dir.path(), 3, 9, 2..=3);
    let export = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let args = ["dataset", "--data", &p(&store), "--out", &p(&out), "--background", "2", "--centred", "3"];
        grasplab(&[&args[..], extra].concat());
        out
    };
    let all_scenes = |idx: &serde_json::Value| {
        let mut s = [scenes(idx, "train"), scenes(idx, "val")].concat();
        s.sort();
        s
    };
    let plain = export("plain", &[]);
    assert_eq!(all_scenes(&index(&plain)).len(), 1, "only the labelled scene");
    assert_eq!(index(&plain)["unlabelled_scenes"], false);

    let with = export("with", &["--unlabelled"]);
    let idx = index(&with);
    assert_eq!(all_scenes(&idx).len(), 3, "{idx}");
    assert_eq!(idx["unlabelled_scenes"], true);
    // The unlabelled scenes' patches are background (2) and centred (3) patches only, 5 each.
    let labelled = all_scenes(&index(&plain))[0];
    let mut per_scene = std::collections::BTreeMap::<i64, Vec<u8>>::new();
    for split in ["train", "val"] {
        let ids: Vec<i64> = npy_body(&with.join(split).join("patch_scene.npy"))
            .chunks(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let classes = npy_body(&with.join(split).join("patch_class.npy"));
        for (id, class) in ids.into_iter().zip(classes) {
            per_scene.entry(id).or_default().push(class);
        }
    }
    assert_eq!(per_scene.len(), 3);
    for (id, classes) in &per_scene {
        if *id == labelled {
            assert!(classes.iter().any(|&c| c <= 1), "the labelled scene keeps its label patches");
        } else {
            assert_eq!(classes.len(), 5, "scene {id}: {classes:?}");
            assert!(classes.iter().all(|&c| c == 2 || c == 3), "scene {id}: {classes:?}");
        }
    }
    // SPEC §5's label rule has nothing to class an unlabelled scene by: a clear error.
    let out = Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args(["dataset", "--data", &p(&store), "--out", &p(&dir.path().join("x")), "--unlabelled"])
        .args(["--label-rule", "spec5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("exact label rule"), "{out:?}");
}

#[test]
fn dataset_pairs_each_patch_with_its_depth_channel_cut_from_the_noise_free_depth_when_asked() {
    // The pairs are the same patches' depth cut again from the true surface: the sensor's patches
    // stay as an export without the flag writes them, and the paired channel reads wherever the
    // sensor's does, and where it lost readings besides.
    let dir = tempfile::tempdir().unwrap();
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let store = store_without_some_labels(dir.path(), 3, 11, 3..=3);
    let export = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let args = ["dataset", "--data", &p(&store), "--out", &p(&out), "--background", "3", "--centred", "4"];
        grasplab(&[&args[..], &["--unlabelled", "--val-fraction", "0.34"], extra].concat());
        out
    };
    let plain = export("plain", &[]);
    let paired = export("paired", &["--noise-free-pairs"]);
    assert!(index(&plain)["noise_free_pairs"].is_null());
    assert!(index(&paired)["noise_free_pairs"].as_str().unwrap().contains("noise-free depth"));
    let side = 224 * 224;
    let (mut lost, mut both, mut close) = (0usize, 0usize, 0usize);
    // The same counts with each patch's sensor depth set against the next patch's pair.
    let (mut both_other, mut close_other) = (0usize, 0usize);
    for split in ["train", "val"] {
        assert!(!plain.join(split).join("patches_noise_free.npy").exists());
        let patches = npy_body(&paired.join(split).join("patches.npy"));
        assert_eq!(patches, npy_body(&plain.join(split).join("patches.npy")), "{split}: the same patches");
        let file = std::fs::read(paired.join(split).join("patches_noise_free.npy")).unwrap();
        let n = patches.len() / (2 * side);
        assert!(n > 0);
        assert!(String::from_utf8_lossy(&file[..128]).contains(&format!("({n}, 224, 224)")), "{split}");
        let noise_free = npy_body(&paired.join(split).join("patches_noise_free.npy"));
        assert_eq!(noise_free.len(), n * side);
        for i in 0..n {
            let sensor = &patches[(2 * i + 1) * side..(2 * i + 2) * side];
            let truth = &noise_free[i * side..(i + 1) * side];
            let other = &noise_free[((i + 1) % n) * side..((i + 1) % n + 1) * side];
            for (&s, &t) in sensor.iter().zip(other) {
                if s > 0 && t > 0 {
                    both_other += 1;
                    close_other += usize::from(s.abs_diff(t) <= 6);
                }
            }
            for (&s, &t) in sensor.iter().zip(truth) {
                match (s, t) {
                    (0, 0) => {}
                    (0, _) => lost += 1,
                    (_, 0) => panic!("{split} patch {i}: the noise-free depth lacks a reading the sensor has"),
                    (s, t) => {
                        both += 1;
                        close += usize::from(s.abs_diff(t) <= 6);
                    }
                }
            }
        }
    }
    assert!(lost > 0, "the sensor lost readings that the noise-free depth keeps");
    // The sensor's noise (a few mm at these heights) and its edges keep the pairs from equal, but
    // most read pixels lie within 6 levels (2 mm) of their pair, and far fewer of another patch's.
    assert!(close * 2 > both, "{close} of {both} read pixels within 6 levels (2 mm)");
    let (share, other_share) = (close as f64 / both as f64, close_other as f64 / both_other.max(1) as f64);
    assert!(share > 2.0 * other_share, "{share:.3} within 6 levels of the pair, {other_share:.3} of another patch's");
}

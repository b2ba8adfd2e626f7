//! The `grasplab` binary: exit codes and one-line errors.

use std::process::Command;

use crate::scenes::ridge;

fn grasplab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_grasplab"))
}

#[test]
fn gt_writes_mask_and_overlay() {
    let dir = tempfile::tempdir().unwrap();
    let depth = dir.path().join("d.png");
    std::fs::write(&depth, ridge(80, 60, 34, 8, 0.67, 0.70, 0.001).to_png16().unwrap()).unwrap();
    let (mask, overlay) = (dir.path().join("m.png"), dir.path().join("o.png"));
    let out = grasplab()
        .args(["gt", "--depth"])
        .arg(&depth)
        .arg("--mask")
        .arg(&mask)
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m = image::open(&mask).unwrap().to_luma8();
    assert_eq!(m.dimensions(), (80, 60));
    assert_eq!(m.get_pixel(37, 30).0, [255]);
    assert_eq!(m.get_pixel(5, 30).0, [0]);
    let o = image::open(&overlay).unwrap().to_rgb8();
    assert_eq!(o.get_pixel(37, 30).0, [0, 255, 0]);
    let floor = o.get_pixel(5, 30).0;
    assert!(floor[0] == floor[1] && floor[1] == floor[2], "grey floor {floor:?}");
}

#[test]
fn gt_fails_with_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.png");
    std::fs::write(&bad, b"not a png at all").unwrap();
    let eight = dir.path().join("eight.png");
    image::GrayImage::new(8, 8).save(&eight).unwrap();
    for (file, needle) in [(&bad, "not an image"), (&eight, "8-bit")] {
        let out = grasplab().args(["gt", "--depth"]).arg(file).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
    let out = grasplab().args(["gt", "--depth", "/nonexistent.png"]).output().unwrap();
    assert!(!out.status.success());
    let out =
        grasplab().args(["gt", "--angle-step", "0", "--depth"]).arg(dir.path().join("missing.png")).output().unwrap();
    assert!(!out.status.success());
}

#[test]
fn classify_takes_test_time_turns_and_refuses_others() {
    let dir = tempfile::tempdir().unwrap();
    let depth = dir.path().join("d.png");
    std::fs::write(&depth, ridge(160, 120, 70, 8, 0.67, 0.70, 0.001).to_png16().unwrap()).unwrap();
    let poses = dir.path().join("poses.json");
    std::fs::write(&poses, r#"[{"x": 74, "y": 60, "theta": 0.0}, {"x": 20, "y": 30, "theta": 1.0}]"#).unwrap();
    let run = |turns: &str| {
        grasplab()
            .args(["classify", "--model", "grasp-depth", "--turns", turns, "--depth"])
            .arg(&depth)
            .arg("--poses")
            .arg(&poses)
            .output()
            .unwrap()
    };
    let scores = |turns: &str| -> Vec<f64> {
        let out = run(turns);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["scores"].as_array().unwrap().iter().map(|s| s["score"].as_f64().unwrap()).collect()
    };
    let (one, four) = (scores("1"), scores("4"));
    assert_eq!(one.len(), 2);
    assert!(one.iter().zip(&four).any(|(a, b)| (a - b).abs() > 1e-4), "turns changed nothing: {one:?} {four:?}");
    let out = run("3");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("[1, 2, 4]"));
}

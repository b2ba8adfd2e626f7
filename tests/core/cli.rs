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

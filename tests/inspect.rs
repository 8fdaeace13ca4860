//! `pixtrack inspect` on the real YCB-Video samples, on a BOP scene the test writes, and on bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

pub(crate) fn pixtrack() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pixtrack"))
}

pub(crate) fn ycb_root() -> Option<PathBuf> {
    let p = std::env::var_os("YCB_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ycb"));
    if p.join("models").is_dir() {
        Some(p)
    } else {
        missing_data(&format!("no YCB data at {} (set YCB_ROOT)", p.display()));
        None
    }
}

/// A test whose data is missing skips with `what` — except under `CI=true`, where it fails: CI has the data, so its
/// absence there is a broken set-up, not a reason to pass.
pub(crate) fn missing_data(what: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true and the test's data is missing: {what}");
    }
    eprintln!("SKIP: {what}");
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = pixtrack().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "pixtrack {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn inspect_real_native_frame() {
    let Some(root) = ycb_root() else { return };
    let v = run_json(&["inspect", root.to_str().unwrap(), "--video", "0000", "--frame", "1"]);
    assert_eq!(v["format"], "ycbv");
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(640), Some(480)));
    assert_eq!(v["K"][0][0].as_f64(), Some(1066.778));
    assert_eq!(v["K"][1][2].as_f64(), Some(241.3109));
    assert_eq!(v["depth_factor"].as_f64(), Some(10000.0));
    let objs = v["objects"].as_array().unwrap();
    let names: Vec<&str> = objs.iter().map(|o| o["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["009_gelatin_box", "025_mug", "061_foam_brick"]);
    assert!((objs[0]["T_cam_obj"][2][3].as_f64().unwrap() - 0.592641).abs() < 1e-6);
    let d = &v["depth"];
    assert!((d["min_m"].as_f64().unwrap() - 0.495).abs() < 1e-6);
    assert!((d["median_m"].as_f64().unwrap() - 0.631).abs() < 1e-6);
    assert!((d["max_m"].as_f64().unwrap() - 1.569).abs() < 1e-6);
    assert!((d["valid_fraction"].as_f64().unwrap() - 0.900338542).abs() < 1e-8);

    let s = run_json(&["inspect", root.to_str().unwrap(), "--video", "data_syn", "--frame", "0"]);
    assert_eq!(s["objects"].as_array().unwrap().len(), 6);
    assert_eq!(s["objects"][2]["name"], "003_cracker_box");
}

/// Writes a one-image BOP scene: obj 2 (cracker box) at a known pose in frame B, mm.
fn write_bop_scene(split: &Path) -> ([f64; 9], [f64; 3]) {
    let scene = split.join("000050");
    std::fs::create_dir_all(scene.join("rgb")).unwrap();
    std::fs::create_dir_all(scene.join("depth")).unwrap();
    let r = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let t = [10.0, -20.0, 900.0];
    std::fs::write(
        scene.join("scene_camera.json"),
        r#"{"629": {"cam_K": [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0], "depth_scale": 0.1}}"#,
    )
    .unwrap();
    std::fs::write(
        scene.join("scene_gt.json"),
        format!(r#"{{"629": [{{"cam_R_m2c": {r:?}, "cam_t_m2c": {t:?}, "obj_id": 2}}]}}"#),
    )
    .unwrap();
    image::RgbImage::from_pixel(32, 24, image::Rgb([1, 2, 3]))
        .save(scene.join("rgb/000629.png"))
        .unwrap();
    // depth_scale 0.1: value 9000 = 900 mm; half the pixels have no measurement
    let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(32, 24, |x, _| {
        image::Luma([if x < 16 { 9000 } else { 0 }])
    });
    depth.save(scene.join("depth/000629.png")).unwrap();
    (r, t)
}

#[test]
fn inspect_bop_scene_in_frames_b_and_y() {
    let dir = tempfile::tempdir().unwrap();
    let (r, t) = write_bop_scene(dir.path());
    let split = dir.path().to_str().unwrap();
    // Without a YCB root the pose stays in frame B, in metres.
    let nowhere = dir.path().join("no-ycb");
    let v = run_json(&[
        "inspect",
        split,
        "--video",
        "50",
        "--frame",
        "629",
        "--ycb-root",
        nowhere.to_str().unwrap(),
    ]);
    assert_eq!(v["format"], "bop");
    assert_eq!(v["model_frame"], "B");
    assert_eq!(v["depth_factor"].as_f64(), Some(10000.0));
    assert!((v["objects"][0]["T_cam_obj"][2][3].as_f64().unwrap() - 0.9).abs() < 1e-12);
    assert!((v["depth"]["median_m"].as_f64().unwrap() - 0.9).abs() < 1e-6);
    assert_eq!(v["depth"]["valid_fraction"].as_f64(), Some(0.5));
    // With the YCB root: converted to frame Y, t_Y = t_B − R c.
    let Some(root) = ycb_root() else { return };
    let v = run_json(&[
        "inspect",
        split,
        "--video",
        "000050",
        "--frame",
        "629",
        "--ycb-root",
        root.to_str().unwrap(),
    ]);
    assert_eq!(v["model_frame"], "Y");
    assert_eq!(v["objects"][0]["name"], "003_cracker_box");
    let frames: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("models/model_frames.json")).unwrap()).unwrap();
    let c: Vec<f64> =
        serde_json::from_value(frames["003_cracker_box"]["c_Y_bbox_center_m(points.xyz)"].clone()).unwrap();
    for i in 0..3 {
        let rc = r[3 * i] * c[0] + r[3 * i + 1] * c[1] + r[3 * i + 2] * c[2];
        let want = t[i] / 1000.0 - rc;
        let got = v["objects"][0]["T_cam_obj"][i][3].as_f64().unwrap();
        assert!((got - want).abs() < 1e-12, "t[{i}] = {got}, expected {want}");
    }
}

#[test]
fn inspect_bad_input_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = pixtrack()
        .args([
            "inspect",
            dir.path().to_str().unwrap(),
            "--video",
            "0007",
            "--frame",
            "1",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_else(|| panic!("no error line in {err}"));
    assert!(
        line.contains("data/0007") && line.contains("video 0007 not found"),
        "{line}"
    );
    let out = pixtrack().args(["inspect"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "usage errors exit with 2");
}

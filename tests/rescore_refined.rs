//! `pixtrack rescore --gt-refined`: rows scored against a refined GT (the GT audit's `NNNNNN-gt.json` files)
//! instead of their own, and a one-line error naming the file when a frame has none. Needs the YCB data (the
//! object's evaluation points and the video's camera): without it the test skips, with `CI=true` it fails.

use crate::inspect::pixtrack;
use harness::protocol::Status;
use harness::records::{pose_to_field, read_records, FrameRecord, RecordWriter};
use nalgebra::{Matrix3, Vector3};
use std::path::{Path, PathBuf};

fn data() -> Option<PathBuf> {
    let p = std::env::var_os("YCB_ROOT")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ycb"));
    if p.join("models/model_frames.json").is_file() {
        return Some(p);
    }
    assert!(
        !std::env::var("CI").is_ok_and(|v| v == "true"),
        "no YCB data at {} (set YCB_ROOT): with CI=true a test whose data is missing fails",
        p.display()
    );
    eprintln!("SKIP: no YCB data at {} (set YCB_ROOT)", p.display());
    None
}

/// A row of frame `frame` whose estimate is 2 mm right of its own GT.
fn row(frame: u32) -> FrameRecord {
    let gt = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.8));
    let est = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.002, 0.0, 0.8));
    FrameRecord {
        method: "pixtrack".into(),
        mode: "rgb".into(),
        video: "0001".into(),
        frame,
        object: "006_mustard_bottle".into(),
        status: Status::Ok,
        relocalized: false,
        add_mm: 2.0,
        adds_mm: 2.0,
        rot_err_deg: 0.0,
        trans_err_mm: 2.0,
        cache_hit: false,
        iterations: 3,
        ms_render: 1.0,
        ms_features: 1.0,
        ms_optimize: 1.0,
        ms_total: 10.0,
        est: pose_to_field(&est),
        gt: pose_to_field(&gt),
        reason: String::new(),
        prj_px: None,
        along_ray_mm: None,
        across_ray_mm: None,
    }
}

#[test]
fn rescore_against_a_refined_gt_and_name_the_missing_file() {
    let Some(ycb) = data() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    let input = run.join("frames.csv");
    let mut w = RecordWriter::append(&input).unwrap();
    w.write(&row(1)).unwrap();
    drop(w);
    // the refined GT puts the object where the estimate is: 2 mm right of the row's own GT
    let refined = tmp.path().join("refined");
    std::fs::create_dir_all(refined.join("0001")).unwrap();
    std::fs::write(
        refined.join("0001/000001-gt.json"),
        r#"{"objects": {"006_mustard_bottle": {"cls_index": 5, "T_cam_obj":
            [[1, 0, 0, 0.002], [0, 1, 0, 0], [0, 0, 1, 0.8], [0, 0, 0, 1]]}}}"#,
    )
    .unwrap();
    let rescore = |extra: &[&str], out: &Path| {
        pixtrack()
            .args(["rescore", input.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(["--ycb-root", ycb.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    };
    let own = run.join("own.csv");
    assert!(rescore(&[], &own).status.success());
    let o = read_records(&own).unwrap();
    assert!((o[0].add_mm - 2.0).abs() < 1e-6, "{}", o[0].add_mm);
    let against = run.join("refined.csv");
    let r = rescore(&["--gt-refined", refined.to_str().unwrap()], &against);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let a = read_records(&against).unwrap();
    assert!(a[0].add_mm < 1e-6 && a[0].trans_err_mm < 1e-6, "{}", a[0].add_mm);
    assert_eq!(a[0].status, Status::Ok);
    // a frame the refined GT lacks: one line naming its file
    let mut w = RecordWriter::append(&input).unwrap();
    w.write(&row(2)).unwrap();
    drop(w);
    let r = rescore(&["--gt-refined", refined.to_str().unwrap()], &run.join("x.csv"));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("000002-gt.json") && err.trim().lines().count() == 1,
        "{err}"
    );
}

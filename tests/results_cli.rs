//! `pixtrack merge`, `pixtrack table` (with its accuracy curves) and `pixtrack overlay` end to end: shards the
//! test writes are merged into what one run would have written, and the model's contour is drawn on a real frame.

use crate::inspect::{pixtrack, ycb_root};
use harness::protocol::Status;
use harness::records::{pose_to_field, FrameRecord, RecordWriter};
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// A scored row of the mustard in `video` at `frame`, `add_mm` off along x (the table and merge tests' fixture).
pub(crate) fn row(video: &str, frame: u32, add_mm: f64) -> FrameRecord {
    let gt = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.8));
    let est = geometry::pose_from_rt(Matrix3::identity(), Vector3::new(add_mm / 1000.0, 0.0, 0.8));
    FrameRecord {
        method: "pixtrack".into(),
        mode: "rgb".into(),
        video: video.into(),
        frame,
        object: "006_mustard_bottle".into(),
        status: Status::Ok,
        relocalized: false,
        add_mm,
        adds_mm: add_mm,
        rot_err_deg: 0.0,
        trans_err_mm: add_mm,
        cache_hit: false,
        iterations: 3,
        ms_render: 1.0,
        ms_features: 1.0,
        ms_optimize: 1.0,
        ms_total: 10.0,
        est: pose_to_field(&est),
        gt: pose_to_field(&gt),
        reason: String::new(),
        prj_px: Some(add_mm * 1066.778 / 800.0),
        along_ray_mm: Some(0.0),
        across_ray_mm: Some(add_mm),
    }
}

/// Appends `rows` to the per-frame CSV at `path`.
pub(crate) fn write_csv(path: &Path, rows: &[FrameRecord]) {
    let mut w = RecordWriter::append(path).unwrap();
    for r in rows {
        w.write(r).unwrap();
    }
}

#[test]
fn merge_shards_then_table_with_curves() {
    let Some(root) = ycb_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two shards of one run: video 0050 frames 1-3 and video 0052 frames 1-2 (a 40 mm miss at 0052/2).
    write_csv(
        &d.join("s0/frames.csv"),
        &[row("0050", 1, 1.0), row("0050", 2, 2.0), row("0050", 3, 3.0)],
    );
    write_csv(&d.join("s1/frames.csv"), &[row("0052", 1, 1.0), row("0052", 2, 40.0)]);
    let out = pixtrack()
        .args(["merge", "--ycb-root", root.to_str().unwrap(), "--out"])
        .arg(d.join("all"))
        .arg(d.join("s1"))
        .arg(d.join("s0"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let merged = harness::records::read_records(&d.join("all/frames.csv")).unwrap();
    let keys: Vec<(String, u32)> = merged.iter().map(|r| (r.video.clone(), r.frame)).collect();
    assert_eq!(
        keys,
        [
            ("0050".into(), 1),
            ("0050".into(), 2),
            ("0050".into(), 3),
            ("0052".into(), 1),
            ("0052".into(), 2)
        ]
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("all/summary.json")).unwrap()).unwrap();
    assert_eq!(summary[0]["frames"], 5);
    // 4 of 5 frames below 15 % of the mustard's 196 mm diameter (29 mm); the 40 mm frame is not.
    assert!((summary[0]["add_below"][2].as_f64().unwrap() - 0.8).abs() < 1e-12);
    assert!(d.join("all/pixtrack_ycbv-test.csv").exists());

    let out = pixtrack()
        .args(["table", "--ycb-root", root.to_str().unwrap(), "--out"])
        .arg(d.join("tables"))
        .arg(d.join("all/frames.csv"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(d.join("tables/paper_table.md")).unwrap();
    assert!(
        md.contains("| 006_mustard_bottle | 0.800 | 0.800 | 0.800 | 0.800 | – |"),
        "{md}"
    );
    for f in ["add_rgb.png", "adds_rgb.png"] {
        let img = image::open(d.join("tables/curves").join(f)).unwrap();
        assert_eq!((img.width(), img.height()), harness::plots::PLOT_SIZE);
    }

    // A row that differs between two inputs is refused, naming it.
    write_csv(&d.join("s2/frames.csv"), &[row("0050", 2, 9.0)]);
    let out = pixtrack()
        .args(["merge", "--ycb-root", root.to_str().unwrap(), "--out"])
        .arg(d.join("bad"))
        .arg(d.join("s0"))
        .arg(d.join("s2"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("video 0050 object 006_mustard_bottle frame 2"), "{err}");
}

#[test]
fn overlay_draws_the_gt_contours_on_a_real_frame() {
    let Some(root) = ycb_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("ov.png");
    let out = pixtrack()
        .args([
            "overlay",
            "--ycb-root",
            root.to_str().unwrap(),
            "--dataset",
            root.to_str().unwrap(),
        ])
        .args(["--video", "0000", "--frame", "1", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (640, 480));
    let green = img.pixels().filter(|p| p.0 == harness::overlay::GT_COLOR).count();
    // Three objects (gelatin box, mug, foam brick), each a closed contour of some hundred pixels, 3 px wide.
    assert!(green > 1500, "contour pixels: {green}");
    // The contour lies on the objects: the label image marks them, and most contour pixels are within 3 px of
    // a labelled pixel (GT poses and label come from the dataset independently).
    let label = image::open(root.join("data/0000/000001-label.png")).unwrap().to_luma8();
    let near_label = |x: u32, y: u32| {
        (x.saturating_sub(3)..=(x + 3).min(639))
            .any(|xx| (y.saturating_sub(3)..=(y + 3).min(479)).any(|yy| label.get_pixel(xx, yy).0[0] != 0))
    };
    let on = img
        .enumerate_pixels()
        .filter(|(x, y, p)| p.0 == harness::overlay::GT_COLOR && near_label(*x, *y))
        .count();
    assert!(
        on as f64 > 0.9 * green as f64,
        "{on} of {green} contour pixels near the labels"
    );
}

#[test]
fn eval_reuse_keeps_a_finished_run_and_tracks_again_when_the_configuration_changed() {
    let Some(root) = ycb_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("hold");
    let eval = |extra: &[&str]| {
        pixtrack()
            .args([
                "eval",
                "--method",
                "hold",
                "--mode",
                "rgb",
                "--objects",
                "009_gelatin_box",
                "--videos",
                "0000",
            ])
            .args(extra)
            .arg("--dataset")
            .arg(&root)
            .arg("--ycb-root")
            .arg(&root)
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap()
    };
    let first = eval(&["--frames", "1:100", "--reuse"]);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let rows = harness::records::read_records(&run.join("frames.csv")).unwrap().len();
    assert!(rows > 0 && run.join("summary.json").is_file());
    // The folder records the build that tracked it.
    let this = harness::provenance::Code::this_build();
    let code = harness::provenance::read_run(&run).unwrap().expect("code.json written");
    assert_eq!(code.builds, vec![this.clone()]);
    // The same again: kept, nothing appended; told when another build tracked it.
    let again = eval(&["--frames", "1:100", "--reuse"]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success() && err.contains("kept"), "{err}");
    assert_eq!(err.contains("this binary is"), !this.same_code(&this), "{err}");
    let older = harness::provenance::Code {
        commit: Some("e".repeat(40)),
        modified: Some(false),
        ..this.clone()
    };
    harness::provenance::record_run(&run, &older, true).unwrap();
    let again = eval(&["--frames", "1:100", "--reuse"]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        again.status.success() && err.contains("kept") && err.contains("tracked by code eeeeeee"),
        "{err}"
    );
    // A table made from the run names that build.
    let tables = dir.path().join("tables");
    let table = pixtrack()
        .args([
            "table",
            "--no-plots",
            "--method",
            "hold",
            "--objects",
            "009_gelatin_box",
            "--out",
        ])
        .arg(&tables)
        .arg("--ycb-root")
        .arg(&root)
        .arg(run.join("frames.csv"))
        .output()
        .unwrap();
    assert!(table.status.success(), "{}", String::from_utf8_lossy(&table.stderr));
    let md = std::fs::read_to_string(tables.join("paper_table.md")).unwrap();
    assert!(md.contains("Code: runs tracked by eeeeeee (1 run)"), "{md}");
    // With --reuse-code a run made by other code is tracked again, and then records this build alone.
    let strict = eval(&["--frames", "1:100", "--reuse", "--reuse-code"]);
    let err = String::from_utf8_lossy(&strict.stderr);
    assert!(strict.status.success() && err.contains("tracking it again"), "{err}");
    assert_eq!(
        harness::provenance::read_run(&run).unwrap().unwrap().builds,
        vec![this.clone()]
    );
    // Kept the next time, unless this binary was built from uncommitted code (then nothing is known the same).
    let again = eval(&["--frames", "1:100", "--reuse", "--reuse-code"]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert_eq!(err.contains("kept"), this.same_code(&this), "{err}");
    assert_eq!(
        harness::records::read_records(&run.join("frames.csv")).unwrap().len(),
        rows
    );
    // Another frame range: tracked again from the start, the field named.
    let other = eval(&["--frames", "1:1", "--reuse"]);
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(other.status.success() && err.contains("`frames."), "{err}");
    assert_eq!(
        harness::records::read_records(&run.join("frames.csv")).unwrap().len(),
        1
    );
    // Without --reuse or --resume an existing run is refused, and its summary stays.
    let plain = eval(&[]);
    assert!(!plain.status.success() && String::from_utf8_lossy(&plain.stderr).contains("--reuse"));
    assert!(run.join("summary.json").is_file());
}

#[test]
fn eval_with_occluders_takes_another_objects_run_of_the_same_protocol() {
    let Some(root) = ycb_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let eval = |args: &[&str], out: &Path| {
        pixtrack()
            .args(["eval", "--mode", "rgb", "--videos", "0000"])
            .args(args)
            .arg("--dataset")
            .arg(&root)
            .arg("--ycb-root")
            .arg(&root)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    // The mug's track (hold: its GT start) as the occluder run, oracle protocol.
    let mug = dir.path().join("mug");
    let o = eval(&["--method", "hold", "--objects", "025_mug"], &mug);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let occ = mug.to_str().unwrap();
    // The gelatin box tracked with the mesh template and `occluders` as its occluder runs.
    let gel = |reloc: &str, occluders: &str, name: &str| {
        let args = [
            "--method",
            "pixtrack",
            "--template",
            "mesh",
            "--objects",
            "009_gelatin_box",
            "--reloc",
            reloc,
            "--occluders",
            occluders,
        ];
        eval(&args, &dir.path().join(name))
    };
    // Another protocol is refused, naming the folder.
    let o = gel("none", occ, "gel_none");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("another protocol") && err.contains(occ),
        "{err}"
    );
    // The same protocol tracks, and the rows and the method's record say occluders were used.
    let o = gel("oracle", occ, "gel");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = harness::records::read_records(&dir.path().join("gel/frames.csv")).unwrap();
    assert!(!rows.is_empty() && rows.iter().all(|r| r.method == "pixtrack+occluders"));
    let method: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("gel/method.json")).unwrap()).unwrap();
    assert_eq!(method["occluder_runs"][0].as_str(), Some(occ));
    // A folder that is no eval run, or a method without occluders, is refused.
    let nothing = dir.path().join("nothing");
    let o = gel("oracle", nothing.to_str().unwrap(), "y");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not a `pixtrack eval` run folder"),
        "{err}"
    );
    let o = eval(
        &["--method", "hold", "--objects", "009_gelatin_box", "--occluders", occ],
        &dir.path().join("z"),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("setting of the pixtrack method"),
        "{err}"
    );
}

/// `results/real.md` is a pure function of the committed per-frame CSVs: `pixtrack table --clips` on them gives
/// every table line of it again (the `Code:` line says which binary tabulated it, so it is left out). Its closing
/// section, the same runs against the GT audit's refined GT (`make real-refined`), is not `table`'s and is left out.
#[test]
fn the_real_report_is_recomputed_from_its_committed_per_frame_csvs() {
    let Some(root) = ycb_root() else { return };
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let committed = repo.join("results/real.md");
    let csvs: Vec<std::path::PathBuf> = ["none", "oracle"]
        .iter()
        .map(|r| repo.join("results/real").join(r).join("frames.csv.gz"))
        .collect();
    if !committed.is_file() || csvs.iter().any(|c| !c.is_file()) {
        crate::inspect::missing_data("results/real.md or results/real/*/frames.csv.gz (make real)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("real.md");
    let out = pixtrack()
        .args([
            "table",
            "--ycb-root",
            root.to_str().unwrap(),
            "--title",
            "Real YCB-Video clips",
            "--clips",
        ])
        .arg(&md)
        .args(&csvs)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table_lines = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .take_while(|l| !l.starts_with("## The same runs against the GT audit's refined GT"))
            .filter(|l| l.starts_with('|') || l.starts_with("Rows:") || l.starts_with("## "))
            .map(String::from)
            .collect()
    };
    let (want, got) = (table_lines(&committed), table_lines(&md));
    assert!(want.len() > 20, "results/real.md has {} table lines", want.len());
    for (w, g) in want.iter().zip(&got) {
        assert_eq!(w, g, "results/real.md differs from its per-frame CSVs");
    }
    assert_eq!(want.len(), got.len());
}

//! Bad inputs and faults against the `pixtrack` binary, one case at a time: each must end in a one-line error
//! naming the file and field (or argument), with exit code 1, or in rows that say they failed — never in a table
//! that looks fine. The data are small fixtures: a YCB root in a temporary folder whose files are symbolic links to
//! the real ones (`../shared/ycb`, or `$YCB_ROOT`), a linked file being replaced by a broken copy (the link is
//! removed first: nothing under the real data is ever written), per-frame CSVs the tests write, and NeRF assets
//! trained in a few milliseconds. Without the data a case skips, saying so; with `CI=true` it fails instead.

use crate::inspect::pixtrack;
use harness::protocol::Status;
use harness::records::{pose_to_field, read_records, FrameRecord, RecordWriter};
use nalgebra::{Matrix3, Vector3};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

/// The real YCB data, or `None` (skip) when missing; a panic with `CI=true`.
fn data() -> Option<PathBuf> {
    let p = std::env::var_os("YCB_ROOT")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ycb"));
    if p.join("data/0001/000001-meta.mat").is_file() && p.join("models/model_frames.json").is_file() {
        return Some(p);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "no YCB data at {} (set YCB_ROOT): with CI=true a case whose data is missing fails",
            p.display()
        );
    }
    eprintln!("SKIP: no YCB data at {} (set YCB_ROOT)", p.display());
    None
}

/// A YCB root in a temporary folder: `image_sets/` and `poses/` linked, `models/` a folder of links, and
/// `data/<video>/` a folder of links to the chosen frames' files.
struct Mini {
    tmp: tempfile::TempDir,
    root: PathBuf,
}

impl Mini {
    fn new(ycb: &Path, video: &str, frames: std::ops::RangeInclusive<u32>) -> Mini {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("ycb");
        std::fs::create_dir_all(root.join("data").join(video)).unwrap();
        for d in ["image_sets", "poses"] {
            std::os::unix::fs::symlink(ycb.join(d), root.join(d)).unwrap();
        }
        std::fs::create_dir_all(root.join("models")).unwrap();
        for e in std::fs::read_dir(ycb.join("models")).unwrap() {
            let e = e.unwrap();
            std::os::unix::fs::symlink(e.path(), root.join("models").join(e.file_name())).unwrap();
        }
        for e in std::fs::read_dir(ycb.join("data").join(video)).unwrap() {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            let n: Option<u32> = name.split('-').next().and_then(|s| s.parse().ok());
            if n.is_some_and(|n| frames.contains(&n)) {
                std::os::unix::fs::symlink(e.path(), root.join("data").join(video).join(&name)).unwrap();
            }
        }
        Mini { tmp, root }
    }

    /// A path in the temporary folder.
    fn path(&self, rel: &str) -> PathBuf {
        self.tmp.path().join(rel)
    }

    /// A file of the root, in place of its link (the link is removed, never written through).
    fn replace(&self, rel: &str, bytes: &[u8]) -> PathBuf {
        let p = self.root.join(rel);
        assert!(p.starts_with(self.tmp.path()));
        std::fs::remove_file(&p).unwrap();
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// A FIFO in place of a file of the root.
    fn fifo(&self, rel: &str) -> PathBuf {
        let p = self.root.join(rel);
        assert!(p.starts_with(self.tmp.path()));
        std::fs::remove_file(&p).unwrap();
        let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
        // SAFETY: a NUL-terminated path; mkfifo reads it only.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        p
    }

    /// The real bytes behind a file of the root.
    fn read(&self, rel: &str) -> Vec<u8> {
        std::fs::read(self.root.join(rel)).unwrap()
    }

    /// `pixtrack eval --dataset <root> --ycb-root <root>` with `args`.
    fn eval(&self, args: &[&str]) -> Output {
        let r = self.root.to_str().unwrap();
        run(&[&["eval", "--dataset", r, "--ycb-root", r], args].concat())
    }
}

/// Runs pixtrack with `args`; a run that takes more than 60 s (a read that blocks) is killed and fails the case.
fn run(args: &[&str]) -> Output {
    let mut child = pixtrack()
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("pixtrack {args:?} hung (killed after 60 s)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Asserts exit code 1 and a one-line error holding every one of `needles`; returns the error.
#[track_caller]
fn refused(out: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "expected exit code 1, stderr: {err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no `error:` line in: {err}"))
        .to_string();
    for n in needles {
        assert!(line.contains(n), "{n:?} not in the error: {line}");
    }
    line
}

#[track_caller]
fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "failed: {err}");
    err
}

const HOLD_0001: [&str; 10] = [
    "--method",
    "hold",
    "--objects",
    "003_cracker_box",
    "--videos",
    "0001",
    "--frames",
    "1:3",
    "--mode",
    "rgbd",
];

// ---- configurations that cannot track: refused before any frame, naming the field ----

fn pixtrack_json(m: &Mini, json: &str, mode: &str) -> Output {
    m.eval(&[
        "--method",
        "pixtrack",
        "--template",
        "mesh",
        "--objects",
        "003_cracker_box",
        "--videos",
        "0001",
        "--frames",
        "1:2",
        "--mode",
        mode,
        "--method-json",
        json,
        "--out",
        m.path("run").to_str().unwrap(),
    ])
}

#[test]
fn configurations_that_cannot_track_are_refused_naming_the_field() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=2);
    for (json, mode, field) in [
        (
            r#"{"align":{"lm":{"max_iterations":[]}}}"#,
            "rgbd",
            "align.lm.max_iterations",
        ),
        (
            r#"{"align":{"lm":{"max_iterations":[0,0,0]}}}"#,
            "rgb",
            "align.lm.max_iterations",
        ),
        (r#"{"strides_rgbd":[]}"#, "rgbd", "strides_rgbd"),
        (r#"{"strides":[]}"#, "rgb", "strides"),
        (r#"{"strides":[1,2,4]}"#, "rgb", "strides"),
        (r#"{"align":{"lm":{"lambda_init":0}}}"#, "rgbd", "align.lm.lambda_init"),
        (
            r#"{"align":{"lm":{"lambda_init":-0.01}}}"#,
            "rgbd",
            "align.lm.lambda_init",
        ),
        (
            r#"{"align":{"lm":{"lambda_factor":0.5}}}"#,
            "rgbd",
            "align.lm.lambda_factor",
        ),
        (r#"{"align":{"passes":0}}"#, "rgb", "align.passes"),
        (r#"{"align":{"finest_levels":0}}"#, "rgb", "align.finest_levels"),
        (r#"{"align":{"depth":{"sigma":0}}}"#, "rgbd", "align.depth.sigma"),
        (
            r#"{"align":{"feature_robust_scale":-1}}"#,
            "rgb",
            "align.feature_robust_scale",
        ),
        (r#"{"cache":{"capacity":0}}"#, "rgb", "cache.capacity"),
        (r#"{"point_voxel_fraction":0}"#, "rgb", "point_voxel_fraction"),
    ] {
        let e = refused(&pixtrack_json(&m, json, mode), &[field]);
        assert!(e.contains("configuration"), "{json}: {e}");
        assert!(!m.path("run/frames.csv").exists(), "{json}: a frame was tracked");
    }
    // an unknown field is named by the parser
    refused(
        &pixtrack_json(&m, r#"{"align":{"lm":{"max_iter":3}}}"#, "rgb"),
        &["max_iter"],
    );
}

// ---- arguments ----

#[test]
fn repeated_objects_or_videos_and_an_out_that_is_a_file_are_refused() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let out = m.path("run");
    let o = out.to_str().unwrap();
    refused(
        &m.eval(&[
            "--method",
            "hold",
            "--objects",
            "003_cracker_box,003_cracker_box",
            "--videos",
            "0001",
            "--out",
            o,
        ]),
        &["--objects", "003_cracker_box", "twice"],
    );
    refused(
        &m.eval(&[
            "--method",
            "hold",
            "--objects",
            "003_cracker_box",
            "--videos",
            "0001,0001",
            "--out",
            o,
        ]),
        &["--videos", "0001", "twice"],
    );
    std::fs::write(m.path("afile"), "x").unwrap();
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", m.path("afile").to_str().unwrap()]].concat()),
        &["afile", "is a file"],
    );
    refused(
        &m.eval(&[
            "--method",
            "hold",
            "--objects",
            "003_cracker_box",
            "--videos",
            "0001",
            "--frames",
            "5:2",
            "--out",
            o,
        ]),
        &["--frames 5:2"],
    );
}

// ---- run folders: resume, lock, torn rows ----

#[test]
fn resume_refuses_a_folder_made_with_another_configuration_naming_the_field() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let out = m.path("run");
    let o = out.to_str().unwrap();
    ok(&m.eval(&[&HOLD_0001[..], &["--out", o]].concat()));
    let before = std::fs::read(out.join("frames.csv")).unwrap();
    fn with(from: &str, to: &'static str) -> Vec<&'static str> {
        let mut a: Vec<&'static str> = HOLD_0001.to_vec();
        let i = a.iter().position(|x| *x == from).unwrap();
        a[i + 1] = to;
        a
    }
    for (args, field) in [
        (with("--mode", "rgb"), "`mode`"),
        (with("--frames", "1:2"), "`frames.1`"),
        (with("--objects", "004_sugar_box"), "`jobs.0.object`"),
    ] {
        refused(
            &m.eval(&[&args[..], &["--out", o, "--resume"]].concat()),
            &[o, field, "--resume"],
        );
    }
    // another method: its config.json says which
    let mut other = HOLD_0001.to_vec();
    other[1] = "pixtrack";
    refused(
        &m.eval(&[&other[..], &["--template", "mesh", "--out", o, "--resume"]].concat()),
        &[o, "`method`"],
    );
    assert_eq!(
        std::fs::read(out.join("frames.csv")).unwrap(),
        before,
        "nothing appended"
    );
    // a pixtrack run folder, resumed with another method configuration: method.json names the field
    let p = m.path("pix");
    let pixargs = |json: &str| -> Vec<String> {
        [
            "--method",
            "pixtrack",
            "--template",
            "mesh",
            "--objects",
            "003_cracker_box",
            "--videos",
            "0001",
            "--frames",
            "1:1",
            "--mode",
            "rgbd",
            "--method-json",
            json,
            "--out",
            p.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let a: Vec<String> = pixargs(r#"{"velocity_factor": 0}"#);
    ok(&m.eval(&a.iter().map(String::as_str).collect::<Vec<_>>()));
    let mut b = pixargs(r#"{"velocity_factor": 0.5}"#);
    b.push("--resume".into());
    refused(
        &m.eval(&b.iter().map(String::as_str).collect::<Vec<_>>()),
        &["method.json field `velocity_factor`"],
    );
    // a folder without config.json cannot be checked
    std::fs::remove_file(out.join("config.json")).unwrap();
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", o, "--resume"]].concat()),
        &["config.json"],
    );
}

#[test]
fn a_locked_run_folder_is_refused_naming_the_holder() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let out = m.path("run");
    std::fs::create_dir_all(&out).unwrap();
    let lock = harness::run_lock::RunLock::acquire(&out, "a test holding the folder").unwrap();
    let pid = format!("pid {}", std::process::id());
    let o = out.to_str().unwrap();
    refused(&m.eval(&[&HOLD_0001[..], &["--out", o]].concat()), &[o, "in use", &pid]);
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", o, "--resume"]].concat()),
        &[o, &pid],
    );
    assert!(!out.join("frames.csv").exists());
    drop(lock);
    ok(&m.eval(&[&HOLD_0001[..], &["--out", o]].concat()));
    // merge locks its --out too
    let merged = m.path("merged");
    std::fs::create_dir_all(&merged).unwrap();
    let _l = harness::run_lock::RunLock::acquire(&merged, "a test").unwrap();
    let r = m.root.to_str().unwrap();
    refused(
        &run(&["merge", "--ycb-root", r, "--out", merged.to_str().unwrap(), o]),
        &[merged.to_str().unwrap(), &pid],
    );
}

/// Rows without their timing columns.
fn untimed(path: &Path) -> Vec<FrameRecord> {
    let mut v = read_records(path).unwrap();
    for r in &mut v {
        (r.ms_render, r.ms_features, r.ms_optimize, r.ms_total) = (0.0, 0.0, 0.0, 0.0);
    }
    v
}

#[test]
fn resume_after_a_kill_or_a_torn_row_gives_the_uninterrupted_poses() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=12);
    let args = |out: &Path| -> Vec<String> {
        [
            "--method",
            "pixtrack",
            "--template",
            "mesh",
            "--objects",
            "003_cracker_box",
            "--videos",
            "0001",
            "--frames",
            "1:12",
            "--mode",
            "rgbd",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    fn strs(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    let full = m.path("full");
    ok(&m.eval(&strs(&args(&full))));
    let want = untimed(&full.join("frames.csv"));
    assert_eq!(want.len(), 12);
    assert!(
        want.iter().any(|r| r.cache_hit),
        "the cache is part of the state a resume must restore"
    );

    // killed (SIGKILL) in the middle of the track
    let killed = m.path("killed");
    let r = m.root.to_str().unwrap();
    let mut child = pixtrack()
        .args([&["eval", "--dataset", r, "--ycb-root", r][..], &strs(&args(&killed))].concat())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let csv = killed.join("frames.csv");
    let start = Instant::now();
    loop {
        let rows = std::fs::read_to_string(&csv).map(|t| t.lines().count()).unwrap_or(0);
        if rows >= 5 || start.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at_kill = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert!(
        at_kill < 13,
        "the run ended before the kill ({at_kill} lines): nothing was interrupted"
    );
    let mut resumed = args(&killed);
    resumed.push("--resume".into());
    ok(&m.eval(&strs(&resumed)));
    assert_eq!(untimed(&csv), want, "a run killed mid-track and resumed");

    // a torn last row (cut inside a field) after 6 whole rows
    let torn = m.path("torn");
    std::fs::create_dir_all(&torn).unwrap();
    for f in ["config.json", "code.json", "data.json", "method.json"] {
        std::fs::copy(full.join(f), torn.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(full.join("frames.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let cut = format!("{}\n{}", lines[..7].join("\n"), &lines[7][..lines[7].len() / 2]);
    std::fs::write(torn.join("frames.csv"), cut).unwrap();
    refused(
        &run(&[
            "table",
            "--ycb-root",
            r,
            "--no-plots",
            "--out",
            m.path("t").to_str().unwrap(),
            torn.join("frames.csv").to_str().unwrap(),
        ]),
        &["frames.csv", "line 8", "torn row", "--resume"],
    );
    let mut resumed = args(&torn);
    resumed.push("--resume".into());
    ok(&m.eval(&strs(&resumed)));
    assert_eq!(untimed(&torn.join("frames.csv")), want, "a torn row redone");
}

// ---- data files ----

/// A MATLAB v5 matrix of doubles (column-major `values`).
fn mat_doubles(name: &str, dims: &[i32], values: &[f64]) -> Vec<u8> {
    fn element(ty: u32, data: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend(ty.to_le_bytes());
        v.extend((data.len() as u32).to_le_bytes());
        v.extend(data);
        v.resize(v.len().div_ceil(8) * 8, 0);
        v
    }
    let mut body = element(6, &[6u32.to_le_bytes(), 0u32.to_le_bytes()].concat());
    body.extend(element(
        5,
        &dims.iter().flat_map(|d| d.to_le_bytes()).collect::<Vec<u8>>(),
    ));
    body.extend(element(1, name.as_bytes()));
    body.extend(element(
        9,
        &values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
    ));
    element(14, &body)
}

/// A meta.mat of one object (class `cls`) at `[R|t]` with the YCB-Video camera.
fn meta_mat(cls: f64, r: Matrix3<f64>, t: Vector3<f64>) -> Vec<u8> {
    let mut out = vec![b' '; 116];
    out[..20].copy_from_slice(b"MATLAB 5.0 MAT-file,");
    out.extend([0u8; 8]);
    out.extend(0x0100u16.to_le_bytes());
    out.extend(b"IM");
    let mut p = Vec::new();
    for c in 0..4 {
        for row in 0..3 {
            p.push(if c < 3 { r[(row, c)] } else { t[row] });
        }
    }
    out.extend(mat_doubles("poses", &[3, 4], &p));
    out.extend(mat_doubles("cls_indexes", &[1, 1], &[cls]));
    out.extend(mat_doubles(
        "intrinsic_matrix",
        &[3, 3],
        &[1066.778, 0.0, 0.0, 0.0, 1067.487, 0.0, 312.9869, 241.3109, 1.0],
    ));
    out.extend(mat_doubles("factor_depth", &[1, 1], &[10000.0]));
    out
}

#[test]
fn a_broken_meta_mat_is_named_by_what_is_wrong_with_it() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let mut k = 0;
    let mut out = || {
        k += 1;
        m.path(&format!("run{k}")).to_str().unwrap().to_string()
    };
    let rel = "data/0001/000002-meta.mat";
    let real = m.read(rel);
    // cut short: truncated, not "variable missing"
    let p = m.replace(rel, &real[..real.len() / 2]);
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", &out()]].concat()),
        &[p.to_str().unwrap(), "MAT-file", "truncated"],
    );
    assert!(
        !m.path("run1/summary.json").exists(),
        "no summary for a run that stopped"
    );
    // a valid file of our own (the cracker box is class 2): loads
    let good = Vector3::new(0.05, -0.02, 0.8);
    m.replace(rel, &meta_mat(2.0, Matrix3::identity(), good));
    ok(&m.eval(&[&HOLD_0001[..], &["--out", m.path("good").to_str().unwrap()]].concat()));
    // a rotation that is no rotation (scaled by 2; a reflection)
    for r in [
        Matrix3::identity() * 2.0,
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)),
    ] {
        let p = m.replace(rel, &meta_mat(2.0, r, good));
        refused(
            &m.eval(&[&HOLD_0001[..], &["--out", &out()]].concat()),
            &[p.to_str().unwrap(), "poses[:,:,0]", "not orthonormal"],
        );
    }
    // the object behind the camera
    let p = m.replace(rel, &meta_mat(2.0, Matrix3::identity(), Vector3::new(0.0, 0.0, -0.8)));
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", &out()]].concat()),
        &[p.to_str().unwrap(), "poses[:,:,0]", "behind the camera"],
    );
    // NaN in the pose
    let p = m.replace(
        rel,
        &meta_mat(2.0, Matrix3::identity(), Vector3::new(f64::NAN, 0.0, 0.8)),
    );
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", &out()]].concat()),
        &[p.to_str().unwrap(), "NaN"],
    );
    // not a MAT-file at all
    let p = m.replace(rel, b"hello");
    refused(
        &m.eval(&[&HOLD_0001[..], &["--out", &out()]].concat()),
        &[p.to_str().unwrap(), "MAT-file"],
    );
}

#[test]
fn a_fifo_in_place_of_a_data_file_is_refused_not_read() {
    let Some(ycb) = data() else { return };
    for rel in [
        "data/0001/000002-meta.mat",
        "data/0001/000002-depth.png",
        "data/0001/000002-color.png",
        "models/model_frames.json",
    ] {
        let m = Mini::new(&ycb, "0001", 1..=3);
        let p = m.fifo(rel);
        refused(
            &m.eval(&[&HOLD_0001[..], &["--out", m.path("run").to_str().unwrap()]].concat()),
            &[p.to_str().unwrap(), "not a regular file"],
        );
    }
}

#[test]
fn a_malformed_model_frames_json_is_named_not_called_missing() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let p = m.replace("models/model_frames.json", b"{\"003_cracker_box\": [1, 2");
    for method in ["hold", "pixtrack"] {
        let mut a = HOLD_0001.to_vec();
        a[1] = method;
        let e = refused(
            &m.eval(
                &[
                    &a[..],
                    &["--template", "mesh", "--out", m.path("run").to_str().unwrap()],
                ]
                .concat(),
            ),
            &[p.to_str().unwrap()],
        );
        assert!(!e.contains("needs models/model_frames.json"), "{e}");
    }
}

#[test]
fn rgbd_frames_without_depth_are_warned_about_and_counted() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    // frame 2's depth all zero, frame 3's depth missing
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480);
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    m.replace("data/0001/000002-depth.png", &png);
    std::fs::remove_file(m.root.join("data/0001/000003-depth.png")).unwrap();
    let out = m.path("run");
    let err = ok(&m.eval(&[&HOLD_0001[..], &["--out", out.to_str().unwrap()]].concat()));
    assert!(
        err.contains("frame 2: no depth measurement") && err.contains("frame 3: no depth measurement"),
        "{err}"
    );
    assert!(
        err.contains("warning: 2 RGB-D frames had no depth measurement"),
        "{err}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s[0]["frames_without_depth"], 2);
    // a resumed run keeps the count of the tracks it keeps
    ok(&m.eval(&[&HOLD_0001[..], &["--out", out.to_str().unwrap(), "--resume"]].concat()));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s[0]["frames_without_depth"], 2);
    // in RGB the depth is not used: nothing to say
    let mut rgb = HOLD_0001.to_vec();
    rgb[9] = "rgb";
    let err = ok(&m.eval(&[&rgb[..], &["--out", m.path("rgb").to_str().unwrap()]].concat()));
    assert!(!err.contains("no depth"), "{err}");
    // merged, the count stays
    let r = m.root.to_str().unwrap();
    let merged = m.path("merged");
    ok(&run(&[
        "merge",
        "--ycb-root",
        r,
        "--out",
        merged.to_str().unwrap(),
        out.to_str().unwrap(),
    ]));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s[0]["frames_without_depth"], 2);
}

#[test]
fn a_frame_the_tracker_cannot_refine_is_a_failed_row_and_the_run_says_so() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0001", 1..=3);
    let out = m.path("run");
    // no level ever has enough points
    let err = ok(&m.eval(&[
        "--method",
        "pixtrack",
        "--template",
        "mesh",
        "--objects",
        "003_cracker_box",
        "--videos",
        "0001",
        "--frames",
        "1:3",
        "--mode",
        "rgbd",
        "--method-json",
        r#"{"align":{"lm":{"min_points":100000000}}}"#,
        "--out",
        out.to_str().unwrap(),
    ]));
    let rows = read_records(&out.join("frames.csv")).unwrap();
    assert_eq!(rows.len(), 3);
    for r in &rows {
        assert_eq!(
            r.status,
            Status::Failed,
            "frame {} at its start pose is not a success",
            r.frame
        );
        assert!(r.reason.starts_with("refine: no level ran"), "{}", r.reason);
    }
    assert!(
        err.contains("warning: 3 of 3 rows failed because the tracker could not estimate them"),
        "{err}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        (s[0]["tracker_failures"].as_u64(), s[0]["add_below"][3].as_f64()),
        (Some(3), Some(0.0))
    );
}

// ---- NeRF assets inconsistent with their manifest ----

/// A NeRF asset of the synthetic box trained for a handful of steps (its quality does not matter: these cases
/// end at the load), its box scaled by `scale`, recorded as object `object`.
fn tiny_asset(object: &str, scale: f64) -> tracker::nerf::ObjectAsset {
    use tracker::nerf::{synthetic, train, BakeConfig, BakedGrid, Manifest, ObjectPoints, PointsConfig, TrainConfig};
    let cfg = TrainConfig {
        hash: tracker::nerf::hash::HashConfig {
            levels: 2,
            features: 2,
            log2_table: 8,
            base_res: 4,
            max_res: 8,
        },
        hidden: vec![4],
        steps: 2,
        rays_per_step: 32,
        occ_res: 8,
        ..TrainConfig::default()
    };
    let h = synthetic::HALF.map(|x| x * scale);
    let views = synthetic::views(2, 16, 0.35, 0.0);
    let (model, report) = train(&views, h.map(|x| -x), h, &cfg, &mut |_| {}).unwrap();
    let bake = BakeConfig {
        alpha_threshold: 0.0,
        ..BakeConfig::default()
    };
    let baked = BakedGrid::bake(&model, &bake);
    ObjectAsset {
        manifest: Manifest {
            format_version: tracker::nerf::FORMAT_VERSION,
            object: object.into(),
            mesh_sha256: "0".repeat(64),
            aabb_min: h.map(|x| -x),
            aabb_max: h,
            diameter_m: 0.1,
            cube: model.cube,
            train_config: cfg,
            bake_config: bake,
            points_config: PointsConfig::default(),
            train_report: report,
            eval: serde_json::json!({}),
            scale: 1.0,
        },
        model,
        baked,
        points: ObjectPoints {
            points: vec![[0.0, 0.01, 0.02]],
            normals: vec![[1.0, 0.0, 0.0]],
            scores: vec![0.5],
        },
    }
}
use tracker::nerf::ObjectAsset;

#[test]
fn an_asset_inconsistent_with_its_manifest_is_refused_at_load() {
    let Some(ycb) = data() else { return };
    let m = Mini::new(&ycb, "0000", 1..=2);
    let assets = m.path("assets");
    let dir = assets.join("025_mug");
    let eval = || {
        m.eval(&[
            "--method",
            "pixtrack",
            "--template",
            "nerf",
            "--assets",
            assets.to_str().unwrap(),
            "--objects",
            "025_mug",
            "--videos",
            "0000",
            "--mode",
            "rgbd",
            "--out",
            m.path("run").to_str().unwrap(),
        ])
    };
    let mug = tiny_asset("025_mug", 1.0);
    let other = tiny_asset("003_cracker_box", 1.5);
    let other_dir = m.path("other");
    other.save(&other_dir).unwrap();
    // another object's baked grid under the mug's manifest
    mug.save(&dir).unwrap();
    std::fs::copy(other_dir.join("baked.bin"), dir.join("baked.bin")).unwrap();
    refused(
        &eval(),
        &[dir.join("baked.bin").to_str().unwrap(), "cube", "manifest.json"],
    );
    // another object's hash grid
    mug.save(&dir).unwrap();
    std::fs::copy(other_dir.join("hashgrid.bin"), dir.join("hashgrid.bin")).unwrap();
    refused(&eval(), &[dir.join("hashgrid.bin").to_str().unwrap(), "cube"]);
    // another object's points
    mug.save(&dir).unwrap();
    let mut far = mug.clone();
    far.points.points = vec![[0.5, 0.5, 0.5]];
    std::fs::create_dir_all(m.path("far")).unwrap();
    far.save_points(&m.path("far")).unwrap();
    std::fs::copy(m.path("far/points.json"), dir.join("points.json")).unwrap();
    refused(&eval(), &[dir.join("points.json").to_str().unwrap(), "points[0]"]);
    // a whole asset of another object in the mug's folder
    other.save(&dir).unwrap();
    refused(
        &eval(),
        &[
            dir.join("manifest.json").to_str().unwrap(),
            "`object`",
            "003_cracker_box",
        ],
    );
    assert!(!m.path("run/frames.csv").exists(), "no frame tracked");
}

// ---- refine ----

#[test]
fn refine_checks_its_start() {
    let Some(ycb) = data() else { return };
    let r = ycb.to_str().unwrap();
    let base = [
        "refine",
        "--ycb-root",
        r,
        "--dataset",
        r,
        "--video",
        "0001",
        "--frame",
        "1",
        "--object",
        "003_cracker_box",
        "--template",
        "mesh",
    ];
    let refine = |extra: &[&str]| run(&[&base[..], extra].concat());
    refused(
        &refine(&["--init", "2,0,0,0, 0,2,0,0, 0,0,2,0.8"]),
        &["--init", "not orthonormal"],
    );
    refused(
        &refine(&["--init", "1,0,0,0, 0,1,0,0, 0,0,-1,0.8"]),
        &["--init", "not orthonormal"],
    );
    refused(
        &refine(&["--init", "1,0,0,0, 0,1,0,0, 0,0,1,-0.8"]),
        &["--init", "behind the camera"],
    );
    refused(
        &refine(&["--init", "1,0,0,NaN, 0,1,0,0, 0,0,1,0.8"]),
        &["--init", "NaN", "not a finite number"],
    );
    refused(
        &refine(&["--init", "1,0,0,0, 0,1,0,0, 0,0,1"]),
        &["--init", "12 numbers"],
    );
    refused(
        &refine(&["--init", "1,0,0,x, 0,1,0,0, 0,0,1,0.8"]),
        &["--init", "\"x\""],
    );
    refused(&refine(&["--perturb", "NaN,3"]), &["--perturb", "finite"]);
    refused(&refine(&["--perturb=-0.01,3"]), &["--perturb", "≥ 0"]);
    refused(&refine(&["--perturb", "0.01,deg"]), &["--perturb", "degrees"]);
}

// ---- table and merge ----

use crate::results_cli::{row, write_csv};

/// `pixtrack table` and `pixtrack merge` on `inputs`: both must refuse them with every one of `needles`.
#[track_caller]
fn both_refuse(ycb: &Path, dir: &Path, inputs: &[&Path], needles: &[&str]) {
    let r = ycb.to_str().unwrap();
    let ins: Vec<&str> = inputs.iter().map(|p| p.to_str().unwrap()).collect();
    let t = dir.join("tables");
    let table = run(&[
        &["table", "--ycb-root", r, "--no-plots", "--out", t.to_str().unwrap()][..],
        &ins,
    ]
    .concat());
    refused(&table, needles);
    assert!(!t.join("paper_table.md").exists(), "a table was written");
    let mo = dir.join("merged");
    let _ = std::fs::remove_dir_all(&mo);
    refused(
        &run(&[&["merge", "--ycb-root", r, "--out", mo.to_str().unwrap()][..], &ins].concat()),
        needles,
    );
    assert!(!mo.join("frames.csv").exists(), "a merge was written");
}

#[test]
fn table_and_merge_refuse_what_would_count_wrong() {
    let Some(ycb) = data() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let good = d.join("a/frames.csv");
    write_csv(&good, &[row("0050", 1, 1.0), row("0050", 2, 2.0)]);
    let text = std::fs::read_to_string(&good).unwrap();
    let header = text.lines().next().unwrap().to_string();
    let line2 = text.lines().nth(1).unwrap().to_string();
    let put = |name: &str, body: &str| {
        let p = d.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // the same file twice, also under another name of the same path
    both_refuse(&ycb, d, &[&good, &good], &[&s(&good), "given twice"]);
    let again = d.join("a/../a/frames.csv");
    both_refuse(&ycb, d, &[&good, &again], &["given twice"]);
    // a row in two files (a copy)
    let copy = put("copy.csv", &text);
    both_refuse(&ycb, d, &[&good, &copy], &[&s(&copy), &s(&good), "frame 1"]);
    // a duplicate row inside one file
    let dup = put("dup.csv", &format!("{text}{line2}\n"));
    both_refuse(&ycb, d, &[&dup], &[&s(&dup), "line 4", "second row", "line 2"]);
    // empty, junk, binary, not gzip
    let empty = put("empty.csv", "");
    both_refuse(&ycb, d, &[&empty], &[&s(&empty), "no row"]);
    let header_only = put("header.csv", &format!("{header}\n"));
    both_refuse(&ycb, d, &[&header_only], &[&s(&header_only), "no row"]);
    let junk = put("junk.csv", "hello,world\n1,2\n");
    both_refuse(
        &ycb,
        d,
        &[&junk],
        &[&s(&junk), "line 1", "not a per-frame CSV", "`method`"],
    );
    let bin = d.join("bin.csv");
    std::fs::write(&bin, [0u8, 159, 146, 150, 255, 10, 1, 2, 3, 10]).unwrap();
    both_refuse(&ycb, d, &[&bin], &[&s(&bin), "line 1"]);
    let notgz = put("x.csv.gz", &text);
    both_refuse(&ycb, d, &[&notgz], &[&s(&notgz), "gzip"]);
    // a torn last row
    let torn = put("torn.csv", &format!("{text}{}", &line2[..40]));
    both_refuse(&ycb, d, &[&torn], &[&s(&torn), "line 4", "torn row"]);
    // a row with fewer fields (cut and followed by another)
    let short = put("short.csv", &format!("{header}\n{}\n", &line2[..60]));
    both_refuse(&ycb, d, &[&short], &[&s(&short), "line 2", "fields"]);
    // impossible values
    let field_of = |name: &str, value: &str| {
        let cols: Vec<&str> = header.split(',').collect();
        let i = cols.iter().position(|c| *c == name).unwrap();
        let mut r = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line2.as_bytes());
        let mut rec: Vec<String> = r.records().next().unwrap().unwrap().iter().map(String::from).collect();
        rec[i] = value.into();
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&rec).unwrap();
        format!("{header}\n{}", String::from_utf8(w.into_inner().unwrap()).unwrap())
    };
    for (name, value, needle) in [
        ("add_mm", "-5", "add_mm"),
        ("add_mm", "NaN", "add_mm"),
        ("add_mm", "inf", "add_mm"),
        ("adds_mm", "abc", "adds_mm"),
        ("rot_err_deg", "-0.1", "rot_err_deg"),
        ("trans_err_mm", "", "trans_err_mm"),
        ("frame", "x", "frame"),
        ("status", "great", "status"),
        ("mode", "depth", "mode"),
        ("ms_total", "-1", "ms_total"),
        ("gt_T_cam_obj", "1 0 0", "gt_T_cam_obj"),
        ("reason", "lost", "reason"),
    ] {
        let p = put(&format!("bad_{name}.csv"), &field_of(name, value));
        both_refuse(&ycb, d, &[&p], &[&s(&p), "line 2", needle]);
    }
    // a missing input
    let missing = d.join("nope/frames.csv");
    both_refuse(&ycb, d, &[&missing], &[&s(&missing), "no per-frame CSV"]);
    // a FIFO is not read (it would block)
    let fifo = d.join("fifo.csv");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path; mkfifo reads it only.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    both_refuse(&ycb, d, &[&fifo], &[&s(&fifo), "not a regular file"]);

    // and the good file alone is fine
    let r = ycb.to_str().unwrap();
    ok(&run(&[
        "table",
        "--ycb-root",
        r,
        "--no-plots",
        "--out",
        d.join("ok").to_str().unwrap(),
        good.to_str().unwrap(),
    ]));
}

//! The classical baselines `icp` (RGB-D, Open3D point-to-plane ICP) and `pnp` (RGB, OpenCV SIFT + PnP-RANSAC over
//! the object's training views) as harness [`Method`]s.
//!
//! The protocol, metrics and CSV stay in Rust; the registration itself runs in ONE persistent Python worker per
//! run ([`crate::worker`]), started from the project's venv. Per frame the tracker sends the previous estimate,
//! the camera and the one image the method needs (depth for `icp`, colour for `pnp`) and gets the new pose back,
//! so every table, plot and the nightly report take these methods unchanged. Per-frame time (`ms_total`) is the
//! whole round trip as the harness sees it; `ms_optimize` is the worker's own compute time.

use crate::error::{HarnessError, Result};
use crate::protocol::{StepInfo, TrackStep};
use crate::run::{Method, Mode};
use crate::worker::{Worker, WorkerConfig};
use datasets::models::{load_object_model, ModelFrames};
use datasets::sequence::Frame;
use geometry::{pose_from_rows, pose_to_rows, Pose};
use nalgebra::{Point3, Rotation3};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Baseline {
    /// Point-to-plane ICP of the model points against the depth in the previous pose's mask (needs depth).
    Icp,
    /// SIFT keypoints against the nearest training views, PnP-RANSAC + LM refinement (colour only).
    Pnp,
}

impl Baseline {
    /// `icp` / `pnp` (the method name in the records).
    pub fn name(self) -> &'static str {
        match self {
            Baseline::Icp => "icp",
            Baseline::Pnp => "pnp",
        }
    }

    /// Parses [`Baseline::name`].
    pub fn parse(s: &str) -> Option<Baseline> {
        [Baseline::Icp, Baseline::Pnp].into_iter().find(|b| b.name() == s)
    }
}

/// Configuration of a baseline run (written next to every result, with the worker's resolved settings).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BaselineConfig {
    /// Which baseline.
    pub baseline: Baseline,
    /// How to start the Python worker.
    pub worker: WorkerConfig,
    /// Folder of the object assets; `pnp` reads its keyframes from `<assets>/<object>/<views_subdir>`.
    pub assets: PathBuf,
    /// Keyframe folder name inside an object's asset folder (training views with `transforms.json`).
    pub views_subdir: String,
    /// Settings passed to the worker's `IcpConfig` / `PnpConfig` (unknown fields are refused there).
    pub options: Value,
}

impl BaselineConfig {
    /// Defaults for `baseline`.
    pub fn new(baseline: Baseline) -> Self {
        BaselineConfig {
            baseline,
            worker: WorkerConfig::default(),
            assets: PathBuf::from("work/objects"),
            views_subdir: "views".into(),
            options: json!({}),
        }
    }
}

/// A baseline over the models of a YCB root.
pub struct BaselineMethod {
    /// `models/` of the YCB root (points.xyz).
    pub models_dir: PathBuf,
    /// `model_frames.json` (diameters), when available.
    pub frames: Option<ModelFrames>,
    /// Settings.
    pub cfg: BaselineConfig,
    worker: Mutex<Option<Arc<Mutex<Worker>>>>,
    resolved: Mutex<Vec<(String, Value)>>,
}

impl BaselineMethod {
    /// The method; the worker starts at the first track.
    pub fn new(models_dir: PathBuf, frames: Option<ModelFrames>, cfg: BaselineConfig) -> Self {
        BaselineMethod {
            models_dir,
            frames,
            cfg,
            worker: Mutex::new(None),
            resolved: Mutex::new(Vec::new()),
        }
    }

    /// Per object opened so far, the worker's resolved settings (for `method.json`).
    pub fn resolved_configs(&self) -> Vec<(String, Value)> {
        self.resolved.lock().map(|r| r.clone()).unwrap_or_default()
    }

    fn worker(&self) -> Result<Arc<Mutex<Worker>>> {
        let mut slot = self.worker.lock().map_err(|_| poisoned())?;
        if let Some(w) = slot.as_ref() {
            return Ok(w.clone());
        }
        let (w, hello) = Worker::start(&self.cfg.worker)?;
        tracing::info!(
            "baseline worker started: {}",
            hello.get("versions").unwrap_or(&serde_json::Value::Null)
        );
        let w = Arc::new(Mutex::new(w));
        *slot = Some(w.clone());
        Ok(w)
    }
}

fn poisoned() -> HarnessError {
    HarnessError::Config("baseline worker lock poisoned".into())
}

impl Method for BaselineMethod {
    type Tracker = BaselineTracker;

    fn tracker(&self, object: &str, mode: Mode) -> Result<BaselineTracker> {
        match (self.cfg.baseline, mode) {
            (Baseline::Icp, Mode::Rgb) => {
                return Err(HarnessError::Config(
                    "--method icp needs depth: run it with --mode rgbd".into(),
                ))
            }
            (Baseline::Pnp, Mode::Rgbd) => tracing::warn!("pnp uses colour only; the depth of each frame is ignored"),
            _ => {}
        }
        let points_xyz = self.models_dir.join(object).join("points.xyz");
        if !points_xyz.is_file() {
            return Err(datasets::DatasetError::not_found(&points_xyz, format!("model points of {object}")).into());
        }
        let mut req = json!({
            "op": "open",
            "method": self.cfg.baseline.name(),
            "object": object,
            "points_xyz": std::path::absolute(&points_xyz).unwrap_or(points_xyz.clone()),
            "config": self.cfg.options,
        });
        if self.cfg.baseline == Baseline::Pnp {
            let views = self.cfg.assets.join(object).join(&self.cfg.views_subdir);
            if !views.join("transforms.json").is_file() {
                return Err(HarnessError::Config(format!(
                    "{}: no keyframes (transforms.json) for pnp: render them with `make views OBJ={object}`",
                    views.display()
                )));
            }
            req["views"] = json!(std::path::absolute(&views).unwrap_or(views));
        }
        let worker = self.worker()?;
        if self.cfg.baseline == Baseline::Pnp {
            tracing::info!("pnp: preparing the keyframes of {object} (SIFT on every training view, once per run)");
        }
        let reply = worker.lock().map_err(|_| poisoned())?.request(&req, &[])?;
        if let Some(p) = reply.get("prepared") {
            tracing::info!("{} worker opened {object}: {p}", self.cfg.baseline.name());
        }
        let handle = reply
            .get("handle")
            .and_then(Value::as_u64)
            .ok_or_else(|| HarnessError::Config("baseline worker: open returned no handle".into()))?;
        if let Ok(mut r) = self.resolved.lock() {
            if !r.iter().any(|(o, _)| o == object) {
                r.push((object.to_string(), reply.get("config").cloned().unwrap_or(Value::Null)));
            }
        }
        Ok(BaselineTracker {
            worker,
            handle,
            baseline: self.cfg.baseline,
            pose: Pose::identity(),
        })
    }

    fn model(&self, object: &str) -> Result<(Vec<Point3<f64>>, f64)> {
        let m = load_object_model(&self.models_dir, object, self.frames.as_ref(), 0)?;
        Ok((m.points, m.diameter_m))
    }
}

/// Per-track state: the previous estimate and the worker's handle of the object.
pub struct BaselineTracker {
    worker: Arc<Mutex<Worker>>,
    handle: u64,
    baseline: Baseline,
    pose: Pose,
}

impl BaselineTracker {
    /// One frame through the worker: the new pose, the worker's compute time (ms), and, where the worker kept the
    /// previous pose because it could not estimate this frame (its `info.status` is `hold`), its reason.
    pub fn estimate(&self, frame: &Frame) -> Result<(Pose, f64, Option<String>)> {
        let k = &frame.intrinsics;
        let (kind, payload): (&str, Vec<u8>) = match self.baseline {
            Baseline::Icp => {
                let d = frame
                    .depth
                    .as_ref()
                    .ok_or_else(|| HarnessError::Config(format!("frame {}: icp needs depth", frame.frame)))?;
                ("depth_f32", d.data.iter().flat_map(|v| v.to_le_bytes()).collect())
            }
            Baseline::Pnp => ("rgb_u8", frame.color.as_raw().clone()),
        };
        let (w, h) = match self.baseline {
            Baseline::Icp => frame.depth.as_ref().map(|d| (d.width, d.height)).unwrap_or((0, 0)),
            Baseline::Pnp => frame.color.dimensions(),
        };
        let rows: Vec<f64> = pose_to_rows(&self.pose).iter().flatten().copied().collect();
        let req = json!({
            "op": "step", "handle": self.handle, "K": [k.fx, k.fy, k.cx, k.cy], "width": w, "height": h,
            "T_prev": rows, "image": kind,
        });
        let reply = self.worker.lock().map_err(|_| poisoned())?.request(&req, &payload)?;
        let t: Vec<f64> = reply
            .get("T")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        if t.len() != 16 || t.iter().any(|v| !v.is_finite()) {
            return Err(HarnessError::Config(format!(
                "baseline worker: step of frame {} returned no finite 4x4 T",
                frame.frame
            )));
        }
        let m: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| t[4 * r + c]));
        let raw = pose_from_rows(&m);
        // re-orthonormalise (the worker's float64 rotation is orthonormal to ~1e-12; this keeps it exact)
        let r = Rotation3::from_matrix_eps(raw.rotation.matrix(), 1e-12, 20, Rotation3::identity());
        let pose = Pose::from_parts(raw.translation, r);
        let info = reply.get("info");
        let held = info.and_then(|i| i.get("status")).and_then(Value::as_str) == Some("hold");
        let failure = held.then(|| {
            let why = info
                .and_then(|i| i.get("reason"))
                .and_then(Value::as_str)
                .unwrap_or("no reason given");
            format!("{}: {why}", self.baseline.name())
        });
        Ok((pose, reply.get("ms").and_then(Value::as_f64).unwrap_or(0.0), failure))
    }
}

impl TrackStep<Frame> for BaselineTracker {
    fn reset(&mut self, t_cam_obj: &Pose) {
        self.pose = *t_cam_obj;
    }

    /// A worker that dies or refuses a frame is an error that stops the run (a broken environment, not a tracking
    /// failure; the run continues with `--resume`).
    fn step(&mut self, frame: &Frame) -> Result<(Pose, StepInfo)> {
        let t0 = std::time::Instant::now();
        let (pose, ms, failure) = self.estimate(frame).map_err(|e| {
            HarnessError::Config(format!("{} baseline, frame {}: {e}", self.baseline.name(), frame.frame))
        })?;
        self.pose = pose;
        let info = StepInfo {
            ms_optimize: ms,
            ms_total: t0.elapsed().as_secs_f64() * 1000.0,
            failure,
            ..Default::default()
        };
        Ok((self.pose, info))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use datasets::sequence::{Sequence, YcbVideoSequence};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn worker_cfg() -> Option<WorkerConfig> {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .to_path_buf();
        let cfg = WorkerConfig {
            python: repo.join(".venv/bin/python"),
            py_path: repo.join("harness/py"),
        };
        let ok = std::process::Command::new(&cfg.python)
            .args(["-c", "import open3d, cv2"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            eprintln!(
                "SKIP: {} cannot import open3d and cv2 (run `make setup`)",
                cfg.python.display()
            );
            return None;
        }
        Some(cfg)
    }

    #[test]
    fn icp_pulls_a_perturbed_start_onto_the_real_gelatin_box_depth() {
        let Ok(root) = datasets::root::YcbRoot::discover(None) else {
            eprintln!("SKIP: no YCB data");
            return;
        };
        let Some(worker) = worker_cfg() else { return };
        let mut cfg = BaselineConfig::new(Baseline::Icp);
        cfg.worker = worker;
        let method = BaselineMethod::new(root.models_dir(), root.model_frames().ok(), cfg);
        assert!(
            method.tracker("009_gelatin_box", Mode::Rgb).is_err(),
            "icp refuses colour-only runs"
        );
        let seq = YcbVideoSequence::open(&root.path, "0000").unwrap();
        let (points, _) = method.model("009_gelatin_box").unwrap();
        for n in seq.frame_numbers().to_vec() {
            let frame = seq.frame(n).unwrap();
            let classes = root.classes().unwrap();
            let class = classes.iter().position(|c| c == "009_gelatin_box").unwrap() as u32 + 1;
            let gt = frame.objects.iter().find(|o| o.class_id == class).unwrap().t_cam_obj;
            // 8 mm and 3° off the truth
            let d = Pose::from_parts(
                Translation3::new(0.005, -0.004, 0.0047),
                UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -1.0, 0.5).normalize() * 3f64.to_radians())
                    .to_rotation_matrix(),
            );
            let start = Pose::from_parts(gt.translation * d.translation, d.rotation * gt.rotation);
            let mut t = method.tracker("009_gelatin_box", Mode::Rgbd).unwrap();
            t.reset(&start);
            let (est, info) = t.step(&frame).unwrap();
            let (a0, a1) = (
                crate::metrics::add(&start, &gt, &points) * 1000.0,
                crate::metrics::add(&est, &gt, &points) * 1000.0,
            );
            // measured on these real Kinect frames: 0.5 / 0.5 mm from 8.1 mm. (Not the mug: ICP slides about its
            // symmetry axis on frame 2, 36 mm ADD even from the truth, a limitation of ICP, not of this test.)
            assert!(a0 > 7.0 && a1 < 2.0, "frame {n}: ADD {a1:.2} mm from {a0:.2} mm");
            assert!(info.ms_total >= info.ms_optimize && info.ms_optimize > 0.0);
        }
        let resolved = method.resolved_configs();
        assert_eq!(resolved.len(), 1);
        assert!(resolved[0].1.get("max_dist_m").is_some(), "{:?}", resolved[0].1);
    }

    #[test]
    fn a_missing_interpreter_is_an_error_naming_it() {
        let cfg = WorkerConfig {
            python: "/nonexistent/python".into(),
            py_path: "harness/py".into(),
        };
        let e = Worker::start(&cfg).err().expect("no interpreter").to_string();
        assert!(e.contains("/nonexistent/python") && e.contains("make setup"), "{e}");
    }
}

//! Other tracked objects as occluders: the estimates of earlier `pixtrack eval` runs of the objects that stand in
//! front of the one being tracked, rasterised (their YCB meshes) into one depth map per frame, which the occlusion
//! mask uses (`QueryFrame::occluder_depth`). In RGB nothing else says where another object hides this one.
//!
//! Only tracker output is used — each occluder's *estimate* at the frame, never its ground truth — so a table made
//! with occluders is still a tracking result. The occluder runs should be made under the same protocol as the run
//! that uses them (`pixtrack eval` refuses a different relocalisation policy): with oracle relocalisation their
//! estimates restart from the GT after a failure, as the tracked object's own do.

use crate::error::{HarnessError, Result};
use crate::records::{pose_from_field, read_records};
use crate::run::Mode;
use datasets::models::{load_mesh_y, ModelFrames};
use geometry::{Intrinsics, Pose};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tracker::align::ReferenceRenderer;
use tracker::lie::ChannelMap;
use tracker::raster::MeshRenderer;

/// The occluder runs of one mode: each object's estimate per (video, frame), and what draws its depth.
pub struct Occluders {
    poses: BTreeMap<(String, u32), Vec<(String, Pose)>>,
    meshes: BTreeMap<String, Box<dyn ReferenceRenderer>>,
}

/// Draws an occluder whose YCB mesh cannot be put in frame Y by a translation (`usable_G_to_Y` false in
/// `model_frames.json`, e.g. the wood block): the caller's renderer of it in frame Y (the NeRF asset), or an
/// error saying how to make one.
pub type Fallback<'a> = &'a dyn Fn(&str) -> Result<Box<dyn ReferenceRenderer>>;

impl Occluders {
    /// Reads the per-frame CSVs of `runs` (run folders or CSV files), keeping the rows of `mode`, and prepares a
    /// depth renderer for each object they estimate: its YCB mesh (untextured, fast), or `fallback` where the mesh
    /// is not usable in frame Y. A run without a row in `mode`, or two rows for the same object and frame, is an
    /// error naming the file.
    pub fn load(
        runs: &[PathBuf],
        mode: Mode,
        models_dir: &Path,
        frames: &ModelFrames,
        fallback: Fallback,
    ) -> Result<Self> {
        let mut poses: BTreeMap<(String, u32), Vec<(String, Pose)>> = BTreeMap::new();
        let mut meshes = BTreeMap::new();
        for run in runs {
            let csv = crate::provenance::frames_csv_of(run);
            let rows = read_records(&csv)?;
            let mut used = 0;
            for r in rows.iter().filter(|r| r.mode == mode.as_str()) {
                let Some(est) = pose_from_field(&r.est) else { continue };
                let at = poses.entry((r.video.clone(), r.frame)).or_default();
                if at.iter().any(|(o, _)| o == &r.object) {
                    return Err(HarnessError::Config(format!(
                        "{}: object {} has two estimates in video {} frame {} (one occluder run per object)",
                        csv.display(),
                        r.object,
                        r.video,
                        r.frame
                    )));
                }
                at.push((r.object.clone(), est));
                used += 1;
                if !meshes.contains_key(&r.object) {
                    let renderer: Box<dyn ReferenceRenderer> = if frames.get(&r.object)?.usable_g_to_y {
                        Box::new(depth_mesh(models_dir, &r.object, frames)?)
                    } else {
                        fallback(&r.object)?
                    };
                    meshes.insert(r.object.clone(), renderer);
                }
            }
            if used == 0 {
                return Err(HarnessError::Config(format!(
                    "{}: no estimate in mode {} to use as an occluder",
                    csv.display(),
                    mode.as_str()
                )));
            }
        }
        Ok(Occluders { poses, meshes })
    }

    /// The objects with an estimate somewhere in these runs.
    pub fn objects(&self) -> Vec<&str> {
        self.meshes.keys().map(String::as_str).collect()
    }

    /// The z-depth (metres, full image, 0 = free) of every occluder but `object` at its estimate in `video` frame
    /// `frame`, the nearest surface where they overlap; `None` when no other object has an estimate there.
    pub fn depth(&self, video: &str, frame: u32, k: &Intrinsics, object: &str) -> Option<ChannelMap> {
        let at = self.poses.get(&(video.to_string(), frame))?;
        let mut out: Option<ChannelMap> = None;
        for (o, pose) in at.iter().filter(|(o, _)| o != object) {
            let Ok(view) = self.meshes[o].render(k, pose) else {
                continue;
            };
            let map = out.get_or_insert_with(|| ChannelMap::zeros(k.width as usize, k.height as usize, 1));
            let [x0, y0] = view.crop_offset;
            for y in 0..view.depth.height {
                for x in 0..view.depth.width {
                    let d = view.depth.data[y * view.depth.width + x];
                    let (fx, fy) = (x0 as usize + x, y0 as usize + y);
                    if d <= 0.0 || fx >= map.width || fy >= map.height {
                        continue;
                    }
                    let cell = &mut map.data[fy * map.width + fx];
                    if *cell == 0.0 || d < *cell {
                        *cell = d;
                    }
                }
            }
        }
        out
    }
}

/// An untextured mesh renderer of `object` (frame Y): only its depth is used.
fn depth_mesh(models_dir: &Path, object: &str, frames: &ModelFrames) -> Result<MeshRenderer> {
    let mesh = load_mesh_y(models_dir, object, frames)?;
    Ok(crate::pixtrack::mesh_renderer(&mesh, Vec::new(), None, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hold::HoldMethod;
    use crate::run::{run_eval, Quiet};
    use datasets::sequence::{Sequence, YcbVideoSequence};

    fn no_fallback(object: &str) -> Result<Box<dyn ReferenceRenderer>> {
        Err(HarnessError::Config(format!("no NeRF for {object} here")))
    }

    #[test]
    fn an_occluder_run_draws_its_estimate_where_the_frame_shows_the_object() {
        let Ok(root) = datasets::root::YcbRoot::discover(None).map_err(|e| eprintln!("SKIP: {e}")) else {
            return;
        };
        let frames = root.model_frames().unwrap();
        let dir = tempfile::tempdir().unwrap();
        // `hold` from the GT start: its estimate at frame 1 of the real video 0000 is the mug's GT there.
        let run = dir.path().join("mug");
        std::fs::create_dir_all(&run).unwrap();
        let cfg = crate::hold::mug_0000(&root.path, run.join("frames.csv"), Some((1, 1)), false);
        let hold = HoldMethod {
            models_dir: root.models_dir(),
            frames: Some(frames.clone()),
        };
        run_eval(&cfg, &hold, &Quiet).unwrap();
        let occ = Occluders::load(&[run.clone()], Mode::Rgbd, &root.models_dir(), &frames, &no_fallback).unwrap();
        assert_eq!(occ.objects(), ["025_mug"]);
        let seq = YcbVideoSequence::open(&root.path, "0000").unwrap();
        let f = seq.frame(1).unwrap();
        let k = f.intrinsics;
        let depth = occ.depth("0000", 1, &k, "003_cracker_box").expect("the mug is there");
        // Where the label image shows the mug, the drawn depth covers it and agrees with the sensor's.
        let label = f.label.as_ref().unwrap();
        let mug_class = f
            .objects
            .iter()
            .find(|o| o.name.as_deref() == Some("025_mug"))
            .unwrap()
            .class_id as u8;
        let sensor = f.depth.as_ref().unwrap();
        let (mut both, mut labelled, mut drawn, mut diffs) = (0, 0, 0, Vec::new());
        for i in 0..depth.data.len() {
            let l = label.as_raw()[i] == mug_class;
            let d = depth.data[i] > 0.0;
            labelled += l as usize;
            drawn += d as usize;
            both += (l && d) as usize;
            if l && d && sensor.data[i] > 0.0 {
                diffs.push((depth.data[i] - sensor.data[i]).abs());
            }
        }
        assert!(labelled > 1000, "{labelled}");
        // The label shows the mug's visible pixels only; the drawing also holds what other objects hide.
        let covered = both as f64 / labelled as f64;
        assert!(
            covered > 0.97,
            "{covered:.3} of the mug's labelled pixels drawn ({drawn} drawn)"
        );
        assert!(drawn < 2 * labelled, "{drawn} drawn against {labelled} labelled");
        diffs.sort_by(f32::total_cmp);
        let med = diffs[diffs.len() / 2];
        assert!(med < 0.01, "median |drawn − sensor| {med} m");
        // The tracked object's own rows are not its own occluder; a frame without estimates has none.
        assert!(occ.depth("0000", 1, &k, "025_mug").is_none());
        assert!(occ.depth("0000", 2, &k, "003_cracker_box").is_none());
        // Only rows of the run's mode count; one object twice at a frame is refused, naming the file.
        let e = Occluders::load(&[run.clone()], Mode::Rgb, &root.models_dir(), &frames, &no_fallback)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("frames.csv") && e.contains("mode rgb"), "{e}");
        let e = Occluders::load(
            &[run.clone(), run.clone()],
            Mode::Rgbd,
            &root.models_dir(),
            &frames,
            &no_fallback,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("two estimates") && e.contains("025_mug"), "{e}");
    }
}

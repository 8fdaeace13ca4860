//! `pixtrack eval`'s driver: the work list (every (video, object) track of the chosen videos and objects),
//! sharding, streaming the frames of each track through the [`protocol`](crate::protocol), appending each
//! scored frame to the per-frame CSV, and resuming a killed run: tracks it finished are kept, the one it was
//! tracking is tracked again from its first frame (so a resumed run's poses equal an uninterrupted run's).
//! RGB-D frames without a single depth measurement are warned about and counted ([`RunReport`], and per track in
//! the CSV's folder, [`crate::depth_gaps`]).
//!
//! The tracking method is anything that implements [`Method`]: it builds a per-track [`TrackStep`] over
//! [`Frame`]s. In `rgb` mode the frames reach the method without depth.

use crate::error::{HarnessError, Result};
use crate::metrics::PointTree;
use crate::protocol::{run_track, ProtocolConfig, Status, TrackStep};
use crate::records::{read_records_for_resume, rewrite_records, FrameRecord, RecordWriter};
use datasets::sequence::{Frame, Sequence, YcbVideoSequence};
use geometry::Pose;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Input modality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Colour only (depth is dropped before the method sees the frame).
    Rgb,
    /// Colour and depth.
    Rgbd,
}

impl Mode {
    /// `rgb` / `rgbd`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Rgb => "rgb",
            Mode::Rgbd => "rgbd",
        }
    }
}

/// One track: an object over (a range of) one video.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TrackJob {
    /// Video id.
    pub video: String,
    /// Object name.
    pub object: String,
}

/// What to run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalConfig {
    /// YCB-Video-format root (the real dataset or a twin): `data/NNNN/`, `image_sets/classes.txt`.
    pub dataset: PathBuf,
    /// The tracks.
    pub jobs: Vec<TrackJob>,
    /// Modality.
    pub mode: Mode,
    /// Failure thresholds and relocalisation.
    pub protocol: ProtocolConfig,
    /// First and last frame number (inclusive); `None` = the whole video.
    pub frames: Option<(u32, u32)>,
    /// The per-frame CSV.
    pub out_csv: PathBuf,
    /// Method name written in every row.
    pub method: String,
    /// Continue a killed run: tracks already complete are kept, a partial one is tracked again from its first frame
    /// (its rows dropped).
    pub resume: bool,
}

/// Splits a sorted work list deterministically: shard `i` of `n` takes every job whose position is `i` mod `n`.
pub fn shard(jobs: &[TrackJob], i: usize, n: usize) -> Result<Vec<TrackJob>> {
    if n == 0 || i >= n {
        return Err(HarnessError::Config(format!("--shard {i}/{n}: need 0 ≤ i < N")));
    }
    let mut sorted = jobs.to_vec();
    sorted.sort();
    Ok(sorted
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, j)| j)
        .collect())
}

/// A tracking method: builds the per-track state machine for one object.
pub trait Method {
    /// The per-track tracker.
    type Tracker: TrackStep<Frame>;
    /// A fresh tracker for `object` in `mode`.
    fn tracker(&self, object: &str, mode: Mode) -> Result<Self::Tracker>;
    /// The object's evaluation points (frame Y, metres) and its diameter in metres.
    fn model(&self, object: &str) -> Result<(Vec<Point3<f64>>, f64)>;
}

/// Progress reports of a run.
pub trait Progress {
    /// A track starts with `frames` frames to do.
    fn start_track(&self, job: &TrackJob, frames: u64);
    /// One more frame done.
    fn frame_done(&self, failed: bool);
    /// The track ended.
    fn end_track(&self);
}

/// No progress output.
pub struct Quiet;
impl Progress for Quiet {
    fn start_track(&self, _: &TrackJob, _: u64) {}
    fn frame_done(&self, _: bool) {}
    fn end_track(&self) {}
}

/// An error when `cfg.out_csv` already holds rows and the run is not a resume (a new run would mix its rows with
/// them).
pub fn refuse_existing(cfg: &EvalConfig) -> Result<()> {
    if !cfg.resume && std::fs::metadata(&cfg.out_csv).is_ok_and(|m| m.is_file() && m.len() > 0) {
        return Err(HarnessError::Config(format!(
            "{} exists: pass --resume to continue it, --reuse to keep or continue it when its configuration is this \
             one's, or remove it",
            cfg.out_csv.display()
        )));
    }
    Ok(())
}

/// What a run did besides its rows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunReport {
    /// Frames scored by this call.
    pub scored: usize,
    /// RGB-D frames that reached the method without a single depth measurement (no depth file, or every pixel 0),
    /// per (video, object): tracked on colour alone although their rows say `rgbd`.
    pub frames_without_depth: BTreeMap<(String, String), usize>,
    /// Tracks of an interrupted run whose rows were dropped to track them again from their first frame (resume).
    pub restarted: Vec<TrackJob>,
    /// The tracks tracked by this call (on resume: those that were not complete).
    pub tracked: Vec<TrackJob>,
}

/// Runs every job, appending to `cfg.out_csv`. Returns the number of frames scored by this call.
pub fn run_eval<M: Method>(cfg: &EvalConfig, method: &M, progress: &dyn Progress) -> Result<usize> {
    run_eval_report(cfg, method, progress).map(|r| r.scored)
}

/// One job with its frames.
struct Planned {
    job: TrackJob,
    class_id: u32,
    seq: YcbVideoSequence,
    numbers: Vec<u32>,
}

/// [`run_eval`] with its [`RunReport`]. With `cfg.resume`, a track whose rows are exactly its frames is kept and
/// any other track's rows (the track a kill interrupted, or one with a torn last row) are dropped and the track is
/// tracked again from its first frame: its motion state and reference cache then are what an uninterrupted run
/// had, so the resumed run's poses equal an uninterrupted run's.
pub fn run_eval_report<M: Method>(cfg: &EvalConfig, method: &M, progress: &dyn Progress) -> Result<RunReport> {
    let classes_path = cfg.dataset.join("image_sets/classes.txt");
    let classes = datasets::image_sets::read_classes(&classes_path)?;
    let (done, torn): (Vec<FrameRecord>, bool) = if cfg.resume && cfg.out_csv.is_file() {
        read_records_for_resume(&cfg.out_csv)?
    } else {
        (vec![], false)
    };
    refuse_existing(cfg)?;
    let mut plans = Vec::with_capacity(cfg.jobs.len());
    for (i, job) in cfg.jobs.iter().enumerate() {
        if cfg.jobs[..i].contains(job) {
            return Err(HarnessError::Config(format!(
                "video {} object {}: listed twice (its rows would be written twice)",
                job.video, job.object
            )));
        }
        let class_id = classes
            .iter()
            .position(|c| c == &job.object)
            .ok_or_else(|| datasets::DatasetError::not_found(&classes_path, format!("object {}", job.object)))?
            as u32
            + 1;
        let seq = YcbVideoSequence::open(&cfg.dataset, &job.video)?;
        let video_dir = cfg.dataset.join("data").join(&job.video);
        let (numbers, missing) = track_frames(seq.frame_numbers(), cfg.frames, &video_dir.display().to_string())?;
        if missing > 0 {
            tracing::warn!(
                "{}: {missing} frames missing between its first and last selected frame ({}–{}); the track jumps \
                 across them (render them, e.g. `make twin`, or choose a range without gaps)",
                video_dir.display(),
                numbers[0],
                numbers[numbers.len() - 1]
            );
        }
        plans.push(Planned {
            job: job.clone(),
            class_id,
            seq,
            numbers,
        });
    }
    let mut report = RunReport::default();
    // the RGB-D frames without depth, per track, kept beside the CSV (crate::depth_gaps): a fresh run starts with
    // none, a resumed one keeps its finished tracks' counts, and each track tracked now writes its own at its end
    let dir = cfg.out_csv.parent().unwrap_or(std::path::Path::new(".")).to_path_buf();
    let mut gaps = if cfg.resume {
        crate::depth_gaps::read(&dir)?
    } else {
        crate::depth_gaps::Counts::new()
    };
    crate::depth_gaps::write(&dir, &gaps)?;
    // resume: which tracks are complete; the rows of the others go
    let mut complete: Vec<bool> = vec![false; plans.len()];
    if cfg.resume && (!done.is_empty() || torn) {
        let of_job = |r: &FrameRecord, p: &Planned| {
            r.method == cfg.method && r.mode == cfg.mode.as_str() && r.video == p.job.video && r.object == p.job.object
        };
        for (k, p) in plans.iter().enumerate() {
            let frames: Vec<u32> = done.iter().filter(|r| of_job(r, p)).map(|r| r.frame).collect();
            complete[k] = frames == p.numbers;
            if !complete[k] && !frames.is_empty() {
                tracing::info!(
                    "{}: video {} object {}: {} rows of an interrupted track dropped; tracking it again from frame {}",
                    cfg.out_csv.display(),
                    p.job.video,
                    p.job.object,
                    frames.len(),
                    p.numbers[0]
                );
                report.restarted.push(p.job.clone());
            }
        }
        let keep: Vec<FrameRecord> = done
            .iter()
            .filter(|r| plans.iter().zip(&complete).all(|(p, c)| *c || !of_job(r, p)))
            .cloned()
            .collect();
        if torn || keep.len() != done.len() {
            rewrite_records(&cfg.out_csv, &keep)?;
        }
    }
    // opened once the first tracker exists: a method that cannot start leaves no file behind
    let mut writer: Option<RecordWriter> = None;
    for (p, complete) in plans.iter().zip(complete) {
        if complete {
            continue;
        }
        let job = &p.job;
        report.tracked.push(job.clone());
        let (points, _diameter) = method.model(&job.object)?;
        let tree = PointTree::new(&points);
        let mut tracker = method.tracker(&job.object, cfg.mode)?;
        let writer = match &mut writer {
            Some(w) => w,
            None => writer.insert(RecordWriter::append(&cfg.out_csv)?),
        };
        progress.start_track(job, p.numbers.len() as u64);
        let mut error: Option<HarnessError> = None;
        let mut without_depth = 0usize;
        let frames = p
            .numbers
            .iter()
            .map_while(|n| match load(&p.seq, *n, p.class_id, cfg.mode) {
                Ok(x) => {
                    if cfg.mode == Mode::Rgbd && !has_depth(&x.1) {
                        tracing::warn!(
                        "video {} frame {n}: no depth measurement in this RGB-D frame (no depth file, or every pixel \
                         0): {} is tracked on colour alone here",
                        job.video,
                        job.object
                    );
                        without_depth += 1;
                    }
                    Some(x)
                }
                Err(e) => {
                    error = Some(e);
                    None
                }
            });
        let mut write_err: Option<HarnessError> = None;
        let tracked = run_track(&mut tracker, frames, &tree, &cfg.protocol, None, |s| {
            if write_err.is_none() {
                let rec = sanitized(FrameRecord::from_scored(
                    &cfg.method,
                    cfg.mode.as_str(),
                    &job.video,
                    &job.object,
                    s,
                ));
                if let Err(e) = writer.write(&rec) {
                    write_err = Some(e);
                }
                report.scored += 1;
                progress.frame_done(s.status == Status::Failed);
            }
        });
        progress.end_track();
        let key = crate::depth_gaps::key(&cfg.method, cfg.mode.as_str(), &job.video, &job.object);
        if without_depth > 0 {
            report
                .frames_without_depth
                .insert((job.video.clone(), job.object.clone()), without_depth);
            gaps.insert(key, without_depth);
        } else {
            gaps.remove(&key);
        }
        crate::depth_gaps::write(&dir, &gaps)?;
        if let Some(e) = error.or(write_err) {
            return Err(e);
        }
        tracked?;
    }
    Ok(report)
}

/// Whether the frame has at least one depth measurement.
fn has_depth(f: &Frame) -> bool {
    f.depth
        .as_ref()
        .is_some_and(|d| d.data.iter().any(|v| v.is_finite() && *v > 0.0))
}

/// A row whose estimate was not a pose (a method returned NaN): failed, its errors infinite, so that no reader takes
/// NaN for a number.
fn sanitized(mut r: FrameRecord) -> FrameRecord {
    let bad = [r.add_mm, r.adds_mm, r.rot_err_deg, r.trans_err_mm]
        .iter()
        .any(|v| v.is_nan());
    if bad {
        r.status = Status::Failed;
        if r.reason.is_empty() || r.reason == crate::protocol::REASON_THRESHOLDS {
            r.reason = "the method returned a pose that is not finite".into();
        }
        for v in [&mut r.add_mm, &mut r.adds_mm, &mut r.rot_err_deg, &mut r.trans_err_mm] {
            if v.is_nan() {
                *v = f64::INFINITY;
            }
        }
        for v in [&mut r.along_ray_mm, &mut r.prj_px] {
            if v.is_some_and(|x| x.is_nan()) {
                *v = None;
            }
        }
        if r.across_ray_mm.is_some_and(|x| x.is_nan()) {
            r.across_ray_mm = None;
        }
    }
    r
}

/// The frames of one track: the video's frame numbers (sorted) within `range` (inclusive), and how many numbers are
/// missing between the first and the last of them. None in the range is an error naming the folder (`what`) and
/// the frames it holds; gaps (frames not rendered, or a sparse sample such as the real frames of
/// `../shared/ycb/real`) are the caller's to warn about: a tracker jumps across them.
pub fn track_frames(numbers: &[u32], range: Option<(u32, u32)>, what: &str) -> Result<(Vec<u32>, u32)> {
    let selected: Vec<u32> = numbers
        .iter()
        .copied()
        .filter(|n| range.is_none_or(|(a, b)| *n >= a && *n <= b))
        .collect();
    if selected.is_empty() {
        let (a, b) = range.unwrap_or((0, u32::MAX));
        return Err(HarnessError::Config(match (numbers.first(), numbers.last()) {
            (Some(f), Some(l)) => format!(
                "{what}: no frame in --frames {a}:{b} (it holds {} frames, numbered {f}–{l})",
                numbers.len()
            ),
            _ => format!("{what}: no frames"),
        }));
    }
    let missing = selected.windows(2).map(|w| w[1] - w[0] - 1).sum();
    Ok((selected, missing))
}

/// Frame `n` of `seq` (depth dropped in RGB mode) with the ground truth of class `class_id`.
pub fn load(seq: &YcbVideoSequence, n: u32, class_id: u32, mode: Mode) -> Result<(u32, Frame, Pose)> {
    let mut f = seq.frame(n)?;
    if mode == Mode::Rgb {
        f.depth = None;
    }
    let gt = f
        .objects
        .iter()
        .find(|o| o.class_id == class_id)
        .map(|o| o.t_cam_obj)
        .ok_or_else(|| {
            HarnessError::Config(format!(
                "video {} frame {n}: no ground truth for class {class_id}",
                seq.id()
            ))
        })?;
    Ok((n, f, gt))
}

#[cfg(test)]
mod tests {
    use super::track_frames;

    #[test]
    fn a_track_takes_the_frames_in_its_range_counts_the_gaps_and_refuses_an_empty_one() {
        let all: Vec<u32> = (1..=10).collect();
        assert_eq!(track_frames(&all, Some((3, 5)), "v").unwrap(), (vec![3, 4, 5], 0));
        assert_eq!(track_frames(&all, None, "v").unwrap().0.len(), 10);
        // a range past the video's end is clipped, not an error
        assert_eq!(track_frames(&all, Some((9, 600)), "v").unwrap(), (vec![9, 10], 0));
        // a twin with only the basin's frames rendered: a 1:600 track would jump 99 frames at a time
        let sparse = [100, 200, 300, 400, 500];
        assert_eq!(
            track_frames(&sparse, Some((1, 600)), "v").unwrap(),
            (sparse.to_vec(), 4 * 99)
        );
        let e = track_frames(&sparse, Some((1, 3)), "work/twin/data/0050")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("work/twin/data/0050") && e.contains("1:3") && e.contains("5 frames") && e.contains("100–500"),
            "{e}"
        );
    }
}

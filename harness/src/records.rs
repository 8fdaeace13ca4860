//! The per-frame CSV of a run: one row per (video, frame, object, mode), appended and flushed as each frame is
//! scored, so a killed run loses nothing; [`read_records`] lets `--resume` find where each track stopped.
//!
//! Columns: `method, mode, video, frame, object, status, relocalized, add_mm, adds_mm, rot_err_deg,
//! trans_err_mm, cache_hit, iterations, ms_render, ms_features, ms_optimize, ms_total, est_T_cam_obj,
//! gt_T_cam_obj, reason, prj_px, along_ray_mm, across_ray_mm` — the poses as 12 space-separated numbers, `[R|t]`
//! row-major, t in metres; `reason` says why a failed row failed (empty when `ok`). Files written before the last
//! four columns existed read with an empty reason, no PRJ, and the ray split computed from the poses.

use crate::error::{HarnessError, Result};
use crate::protocol::{Scored, Status};
use geometry::{pose_from_rt, Pose};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One CSV row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Tracking method (`pixtrack`, `icp`, …).
    pub method: String,
    /// `rgb` or `rgbd`.
    pub mode: String,
    /// Video id.
    pub video: String,
    /// Frame number.
    pub frame: u32,
    /// Object name.
    pub object: String,
    /// `ok` or `failed`.
    pub status: Status,
    /// Restarted from the ground truth before this frame.
    pub relocalized: bool,
    /// ADD, millimetres.
    pub add_mm: f64,
    /// ADD-S, millimetres.
    pub adds_mm: f64,
    /// Rotation error, degrees.
    pub rot_err_deg: f64,
    /// Translation error, millimetres.
    pub trans_err_mm: f64,
    /// Reference served from the cache.
    pub cache_hit: bool,
    /// Optimiser iterations.
    pub iterations: u32,
    /// Reference render, ms.
    pub ms_render: f64,
    /// Feature extraction, ms.
    pub ms_features: f64,
    /// Optimisation, ms.
    pub ms_optimize: f64,
    /// Whole step, ms.
    pub ms_total: f64,
    /// Estimated `[R|t]`, 12 numbers row-major, metres.
    #[serde(rename = "est_T_cam_obj")]
    pub est: String,
    /// Ground-truth `[R|t]`, 12 numbers row-major, metres.
    #[serde(rename = "gt_T_cam_obj")]
    pub gt: String,
    /// Why the frame failed: the protocol's thresholds or the tracker's own reason; empty when `ok`.
    #[serde(default)]
    pub reason: String,
    /// PRJ, the mean 2D reprojection error of the evaluation points, pixels (empty where unknown).
    #[serde(default)]
    pub prj_px: Option<f64>,
    /// Translation error along the viewing ray of the ground truth, mm (+ = estimate too far).
    #[serde(default)]
    pub along_ray_mm: Option<f64>,
    /// Translation error across the viewing ray, mm.
    #[serde(default)]
    pub across_ray_mm: Option<f64>,
}

/// A pose as 12 space-separated numbers, `[R|t]` row-major, each in the shortest form that reads back to the same
/// `f64` (so a resumed run continues from exactly the saved state).
pub fn pose_to_field(p: &Pose) -> String {
    let m = p.rotation.matrix();
    let t = p.translation.vector;
    let mut v = Vec::with_capacity(12);
    for r in 0..3 {
        for c in 0..3 {
            v.push(format!("{}", m[(r, c)]));
        }
        v.push(format!("{}", t[r]));
    }
    v.join(" ")
}

/// Parses [`pose_to_field`]'s format.
pub fn pose_from_field(s: &str) -> Option<Pose> {
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().ok()).collect::<Option<_>>()?;
    if v.len() != 12 {
        return None;
    }
    let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    Some(pose_from_rt(r, Vector3::new(v[3], v[7], v[11])))
}

impl FrameRecord {
    /// The row of a scored frame.
    pub fn from_scored(method: &str, mode: &str, video: &str, object: &str, s: &Scored) -> Self {
        FrameRecord {
            method: method.into(),
            mode: mode.into(),
            video: video.into(),
            frame: s.frame,
            object: object.into(),
            status: s.status,
            relocalized: s.relocalized,
            add_mm: s.add_m * 1000.0,
            adds_mm: s.adds_m * 1000.0,
            rot_err_deg: s.rot_err_deg,
            trans_err_mm: s.trans_err_m * 1000.0,
            cache_hit: s.info.cache_hit,
            iterations: s.info.iterations,
            ms_render: s.info.ms_render,
            ms_features: s.info.ms_features,
            ms_optimize: s.info.ms_optimize,
            ms_total: s.info.ms_total,
            est: pose_to_field(&s.est),
            gt: pose_to_field(&s.gt),
            reason: s.reason.clone(),
            prj_px: s.prj_px,
            along_ray_mm: Some(s.along_ray_m * 1000.0),
            across_ray_mm: Some(s.across_ray_m * 1000.0),
        }
    }

    /// Fills the ray split from the poses where the row lacks it (files from before those columns).
    fn complete(mut self) -> Self {
        if self.along_ray_mm.is_none() || self.across_ray_mm.is_none() {
            if let (Some(est), Some(gt)) = (pose_from_field(&self.est), pose_from_field(&self.gt)) {
                let e = crate::metrics::ray_errors(&est, &gt);
                self.along_ray_mm = Some(e.along_ray_mm);
                self.across_ray_mm = Some(e.across_ray_mm);
            }
        }
        self
    }
}

/// Appends rows to a per-frame CSV, writing the header only when the file is new or empty; every row is
/// flushed at once.
pub struct RecordWriter {
    path: PathBuf,
    inner: csv::Writer<std::fs::File>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> HarnessError {
    HarnessError::Config(format!("{}: {e}", path.display()))
}

impl RecordWriter {
    /// Opens `path` for appending (creating parent folders). A last line left unfinished by a killed run is cut
    /// off first, so appended rows start on a line of their own.
    pub fn append(path: &Path) -> Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        if let Ok(bytes) = std::fs::read(path) {
            if !bytes.is_empty() && !bytes.ends_with(b"\n") {
                let keep = bytes.iter().rposition(|b| *b == b'\n').map(|i| i + 1).unwrap_or(0);
                std::fs::write(path, &bytes[..keep]).map_err(|e| io_err(path, e))?;
            }
        }
        let fresh = std::fs::metadata(path).map(|m| m.len() == 0).unwrap_or(true);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        let inner = csv::WriterBuilder::new().has_headers(fresh).from_writer(file);
        Ok(RecordWriter {
            path: path.to_path_buf(),
            inner,
        })
    }
    /// Writes and flushes one row.
    pub fn write(&mut self, r: &FrameRecord) -> Result<()> {
        self.inner.serialize(r).map_err(|e| io_err(&self.path, e))?;
        self.inner.flush().map_err(|e| io_err(&self.path, e))
    }
}

/// Writes `rows` as a whole per-frame CSV at `path` (gzip-compressed when the name ends in `.gz`, reproducibly: no
/// name or time in the gzip header), through a temporary file renamed into place, so a reader never sees half a file.
pub fn write_records(path: &Path, rows: &[FrameRecord]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    }
    let tmp = path.with_extension("tmp");
    {
        let file = std::fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        let out: Box<dyn std::io::Write> = if path.extension().is_some_and(|e| e == "gz") {
            Box::new(flate2::write::GzEncoder::new(file, flate2::Compression::best()))
        } else {
            Box::new(std::io::BufWriter::new(file))
        };
        let mut w = csv::Writer::from_writer(out);
        for r in rows {
            w.serialize(r).map_err(|e| io_err(&tmp, e))?;
        }
        w.flush().map_err(|e| io_err(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// Reads a per-frame CSV (gzip-compressed when the name ends in `.gz`, as the committed result CSVs are). A last
/// line cut by a crash (unparsable) is dropped; a bad line elsewhere is an error naming the file and line.
pub fn read_records(path: &Path) -> Result<Vec<FrameRecord>> {
    let file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let input: Box<dyn std::io::Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(std::io::BufReader::new(file)))
    } else {
        Box::new(std::io::BufReader::new(file))
    };
    let mut rdr = csv::ReaderBuilder::new().flexible(true).from_reader(input);
    let rows: Vec<std::result::Result<FrameRecord, csv::Error>> = rdr.deserialize().collect();
    let n = rows.len();
    let mut out = Vec::with_capacity(n);
    for (i, r) in rows.into_iter().enumerate() {
        match r {
            Ok(r) => out.push(r.complete()),
            Err(_) if i + 1 == n => break,
            Err(e) => return Err(io_err(path, format!("line {}: {e}", i + 2))),
        }
    }
    Ok(out)
}

/// The records grouped by `key` (e.g. (method, mode, object)), groups in key order, rows in input order.
pub fn group_by<'a, K: Ord>(
    records: &'a [FrameRecord],
    key: impl Fn(&FrameRecord) -> K,
) -> std::collections::BTreeMap<K, Vec<&'a FrameRecord>> {
    let mut groups: std::collections::BTreeMap<K, Vec<&'a FrameRecord>> = std::collections::BTreeMap::new();
    for r in records {
        groups.entry(key(r)).or_default().push(r);
    }
    groups
}

/// Merges the rows of several runs or shards into one list sorted by (method, mode, video, object, frame). The
/// same row given twice (a shard listed twice) is kept once; two different rows for the same key are an error,
/// because a merge must not pick a winner silently.
pub fn merge_records(rows: Vec<FrameRecord>) -> Result<Vec<FrameRecord>> {
    let mut by_key: std::collections::BTreeMap<(String, String, String, String, u32), FrameRecord> =
        std::collections::BTreeMap::new();
    for r in rows {
        let key = (
            r.method.clone(),
            r.mode.clone(),
            r.video.clone(),
            r.object.clone(),
            r.frame,
        );
        match by_key.get(&key) {
            Some(old) if *old == r => {}
            Some(_) => {
                return Err(HarnessError::Config(format!(
                    "merge: two different rows for method {} mode {} video {} object {} frame {} (overlapping \
                     shards or runs?)",
                    key.0, key.1, key.2, key.3, key.4
                )))
            }
            None => {
                by_key.insert(key, r);
            }
        }
    }
    Ok(by_key.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::StepInfo;

    fn scored(frame: u32) -> Scored {
        let p = geometry::pose_from_quat(0.9, 0.1, 0.2, -0.3, Vector3::new(0.01, 0.02, 0.7));
        Scored {
            frame,
            est: p,
            gt: p,
            add_m: 0.001,
            adds_m: 0.0005,
            rot_err_deg: 0.1,
            trans_err_m: 0.002,
            along_ray_m: 0.0,
            across_ray_m: 0.0,
            prj_px: None,
            reason: String::new(),
            status: Status::Ok,
            relocalized: false,
            info: StepInfo {
                ms_total: 12.5,
                ..Default::default()
            },
        }
    }

    #[test]
    fn append_resume_and_torn_last_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("run/frames.csv");
        {
            let mut w = RecordWriter::append(&p).unwrap();
            w.write(&FrameRecord::from_scored(
                "pixtrack",
                "rgb",
                "0050",
                "003_cracker_box",
                &scored(1),
            ))
            .unwrap();
        }
        {
            let mut w = RecordWriter::append(&p).unwrap(); // a resumed run: no second header
            w.write(&FrameRecord::from_scored(
                "pixtrack",
                "rgb",
                "0050",
                "003_cracker_box",
                &scored(2),
            ))
            .unwrap();
        }
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.matches("method,mode").count(), 1);
        std::fs::write(&p, format!("{text}pixtrack,rgb,0050,3,003_cr")).unwrap(); // killed mid-row
        let rows = read_records(&p).unwrap();
        assert_eq!(rows.iter().map(|r| r.frame).collect::<Vec<_>>(), [1, 2]);
        RecordWriter::append(&p)
            .unwrap()
            .write(&FrameRecord::from_scored(
                "pixtrack",
                "rgb",
                "0050",
                "003_cracker_box",
                &scored(3),
            ))
            .unwrap();
        assert_eq!(
            read_records(&p).unwrap().iter().map(|r| r.frame).collect::<Vec<_>>(),
            [1, 2, 3]
        );
        assert!((rows[1].add_mm - 1.0).abs() < 1e-12);
        let back = pose_from_field(&rows[0].est).unwrap();
        assert!((back.to_homogeneous() - scored(1).est.to_homogeneous()).norm() < 1e-8);
    }

    fn row(frame: u32, shard_video: &str) -> FrameRecord {
        FrameRecord::from_scored("pixtrack", "rgb", shard_video, "003_cracker_box", &scored(frame))
    }

    #[test]
    fn merge_sorts_dedupes_and_refuses_conflicts() {
        let a = vec![row(2, "0050"), row(1, "0050")];
        let b = vec![row(1, "0054"), row(1, "0050")]; // 0050/1 listed twice, identical
        let m = merge_records(a.into_iter().chain(b).collect()).unwrap();
        let keys: Vec<(String, u32)> = m.iter().map(|r| (r.video.clone(), r.frame)).collect();
        assert_eq!(keys, [("0050".into(), 1), ("0050".into(), 2), ("0054".into(), 1)]);
        let mut other = row(1, "0050");
        other.add_mm = 9.0;
        let err = merge_records(vec![row(1, "0050"), other]).unwrap_err().to_string();
        assert!(err.contains("video 0050") && err.contains("frame 1"), "{err}");
    }

    #[test]
    fn reads_gzip_compressed_csv() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("frames.csv");
        RecordWriter::append(&plain).unwrap().write(&row(7, "0050")).unwrap();
        let gz = dir.path().join("frames.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(&gz).unwrap(), flate2::Compression::best());
        enc.write_all(&std::fs::read(&plain).unwrap()).unwrap();
        enc.finish().unwrap();
        assert_eq!(read_records(&gz).unwrap(), read_records(&plain).unwrap());
        assert_eq!(read_records(&gz).unwrap()[0].frame, 7);
    }
}

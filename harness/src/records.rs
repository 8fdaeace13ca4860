//! The per-frame CSV of a run: one row per (video, frame, object, mode), appended whole (one `write` per row) as
//! each frame is scored, so a killed run loses nothing but the row it was writing; [`read_records_for_resume`] lets `--resume` find which tracks are done.
//! [`read_records`] checks what it reads (header, field counts, values, duplicate keys, a torn last line) and
//! [`read_inputs`] what `pixtrack table` and `merge` are given (the same file twice, an empty one, a key in two
//! files); every error names the file and line.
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

/// The columns a per-frame CSV must have (the last four are optional: files from before them read without).
const REQUIRED_COLUMNS: [&str; 19] = [
    "method",
    "mode",
    "video",
    "frame",
    "object",
    "status",
    "relocalized",
    "add_mm",
    "adds_mm",
    "rot_err_deg",
    "trans_err_mm",
    "cache_hit",
    "iterations",
    "ms_render",
    "ms_features",
    "ms_optimize",
    "ms_total",
    "est_T_cam_obj",
    "gt_T_cam_obj",
];

/// The header line this build writes.
fn header_line() -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    // serialising one row writes the header from the field names
    let _ = w.serialize(FrameRecord {
        method: String::new(),
        mode: String::new(),
        video: String::new(),
        frame: 0,
        object: String::new(),
        status: Status::Ok,
        relocalized: false,
        add_mm: 0.0,
        adds_mm: 0.0,
        rot_err_deg: 0.0,
        trans_err_mm: 0.0,
        cache_hit: false,
        iterations: 0,
        ms_render: 0.0,
        ms_features: 0.0,
        ms_optimize: 0.0,
        ms_total: 0.0,
        est: String::new(),
        gt: String::new(),
        reason: String::new(),
        prj_px: None,
        along_ray_mm: None,
        across_ray_mm: None,
    });
    let bytes = w.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    text.lines().next().unwrap_or_default().to_string()
}

/// Appends rows to a per-frame CSV, writing the header only when the file is new or empty. Each row is written
/// whole, header and line end included, by one `write` on a file opened for appending, so a killed run leaves
/// whole rows and at most one last line without its line end (which [`read_records`] refuses and
/// [`read_records_for_resume`] drops).
pub struct RecordWriter {
    path: PathBuf,
    file: std::fs::File,
    header: bool,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> HarnessError {
    HarnessError::Config(format!("{}: {e}", path.display()))
}

/// An error unless `path` is missing or a regular file: a FIFO or a device would block the read, a folder is not
/// a file.
pub fn require_regular(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(io_err(
            path,
            if m.is_dir() {
                "is a folder, not a file"
            } else {
                "not a regular file (a FIFO, socket or device)"
            },
        )),
        _ => Ok(()),
    }
}

impl RecordWriter {
    /// Opens `path` for appending (creating parent folders). A last line left unfinished by a killed run is cut
    /// off first, so appended rows start on a line of their own. A file whose header is not this build's (written
    /// with other columns) is refused: rows appended to it would not line up with its header.
    pub fn append(path: &Path) -> Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        require_regular(path)?;
        if let Ok(bytes) = std::fs::read(path) {
            if !bytes.is_empty() && !bytes.ends_with(b"\n") {
                let keep = bytes.iter().rposition(|b| *b == b'\n').map(|i| i + 1).unwrap_or(0);
                std::fs::write(path, &bytes[..keep]).map_err(|e| io_err(path, e))?;
            }
            let first = bytes.split(|b| *b == b'\n').next().unwrap_or_default();
            let first = String::from_utf8_lossy(first);
            let want = header_line();
            if bytes.contains(&b'\n') && first.trim_end_matches('\r') != want {
                return Err(io_err(
                    path,
                    format!(
                        "line 1: written with other columns than this build's ({}); rows cannot be appended to it: \
                         track the run again in a new folder",
                        first.trim_end()
                    ),
                ));
            }
        }
        let fresh = std::fs::metadata(path).map(|m| m.len() == 0).unwrap_or(true);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        Ok(RecordWriter {
            path: path.to_path_buf(),
            file,
            header: fresh,
        })
    }
    /// Writes one row (with the header first when the file is new) in one `write`.
    pub fn write(&mut self, r: &FrameRecord) -> Result<()> {
        use std::io::Write;
        let mut w = csv::WriterBuilder::new()
            .has_headers(self.header)
            .from_writer(Vec::new());
        w.serialize(r).map_err(|e| io_err(&self.path, e))?;
        let bytes = w.into_inner().map_err(|e| io_err(&self.path, e.error()))?;
        self.file.write_all(&bytes).map_err(|e| io_err(&self.path, e))?;
        self.header = false;
        Ok(())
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

/// Rewrites `path` with `rows` only (header first), through a temporary file and a rename, so that a crash leaves
/// the old file or the new one.
pub fn rewrite_records(path: &Path, rows: &[FrameRecord]) -> Result<()> {
    let tmp = path.with_extension("csv.tmp");
    let _ = std::fs::remove_file(&tmp);
    {
        let mut w = RecordWriter::append(&tmp)?;
        for r in rows {
            w.write(r)?;
        }
        w.file.sync_all().map_err(|e| io_err(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// A row's key: (method, mode, video, object, frame).
pub type RecordKey = (String, String, String, String, u32);

impl FrameRecord {
    /// The row's key: (method, mode, video, object, frame); a run has one row per key.
    pub fn key(&self) -> RecordKey {
        (
            self.method.clone(),
            self.mode.clone(),
            self.video.clone(),
            self.object.clone(),
            self.frame,
        )
    }

    /// What is wrong with the row's values, as (field, what), or `None`: errors must be numbers ≥ 0 (infinite
    /// only in a failed row), times finite and ≥ 0, the poses 12 numbers (the GT's finite), an `ok` row without a
    /// failure reason, a known mode.
    pub fn invalid_field(&self) -> Option<(&'static str, String)> {
        let failed = self.status == Status::Failed;
        if self.mode != "rgb" && self.mode != "rgbd" {
            return Some(("mode", format!("{:?} is neither rgb nor rgbd", self.mode)));
        }
        for (name, v) in [
            ("add_mm", self.add_mm),
            ("adds_mm", self.adds_mm),
            ("rot_err_deg", self.rot_err_deg),
            ("trans_err_mm", self.trans_err_mm),
        ] {
            if v.is_nan() || v < 0.0 || (v.is_infinite() && !failed) {
                return Some((
                    name,
                    format!("{v} is not an error (a number ≥ 0, infinite only in a failed row)"),
                ));
            }
        }
        for (name, v) in [
            ("ms_render", self.ms_render),
            ("ms_features", self.ms_features),
            ("ms_optimize", self.ms_optimize),
            ("ms_total", self.ms_total),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Some((name, format!("{v} is not a time (a finite number ≥ 0)")));
            }
        }
        if let Some(v) = self.prj_px {
            if v.is_nan() || v < 0.0 {
                return Some(("prj_px", format!("{v} is not a reprojection error (≥ 0)")));
            }
        }
        for (name, v) in [
            ("along_ray_mm", self.along_ray_mm),
            ("across_ray_mm", self.across_ray_mm),
        ] {
            if let Some(v) = v {
                if v.is_nan() || (v.is_infinite() && !failed) || (name == "across_ray_mm" && v < 0.0) {
                    return Some((name, format!("{v} is not a distance")));
                }
            }
        }
        match pose_from_field(&self.gt) {
            Some(p) if geometry::pose_is_finite(&p) => {}
            _ => return Some(("gt_T_cam_obj", "not 12 finite numbers".into())),
        }
        if pose_from_field(&self.est).is_none() {
            return Some(("est_T_cam_obj", "not 12 numbers".into()));
        }
        if !failed && !self.reason.is_empty() {
            return Some(("reason", format!("an ok row with a failure reason ({:?})", self.reason)));
        }
        None
    }
}

/// Reads a per-frame CSV (gzip-compressed when the name ends in `.gz`, as the committed result CSVs are) and checks
/// it: the header names the per-frame columns, every row has as many fields as the header and parses, its values
/// are plausible ([`FrameRecord::invalid_field`]), and no key appears twice. A last line without its line end (a
/// row a killed run was writing) is an error too: in a finished run it is corruption (`--resume` repairs it, with
/// [`read_records_for_resume`]). Errors name the file and the line. An empty file is no rows.
pub fn read_records(path: &Path) -> Result<Vec<FrameRecord>> {
    read_checked(path, false).map(|(rows, _)| rows)
}

/// [`read_records`] for `--resume`: a last line without its line end is dropped instead (`true` when one was).
pub fn read_records_for_resume(path: &Path) -> Result<(Vec<FrameRecord>, bool)> {
    read_checked(path, true)
}

/// Reads the whole file, decompressed.
fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    require_regular(path)?;
    let file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let mut bytes = Vec::new();
    if path.extension().is_some_and(|e| e == "gz") {
        flate2::read::GzDecoder::new(std::io::BufReader::new(file))
            .read_to_end(&mut bytes)
            .map_err(|e| io_err(path, format!("not a readable gzip file ({e})")))?;
    } else {
        std::io::BufReader::new(file)
            .read_to_end(&mut bytes)
            .map_err(|e| io_err(path, e))?;
    }
    Ok(bytes)
}

fn read_checked(path: &Path, drop_torn: bool) -> Result<(Vec<FrameRecord>, bool)> {
    let mut bytes = read_bytes(path)?;
    // a file that is not a per-frame CSV at all is named as such, before its ending is looked at
    if !bytes.is_empty() {
        let first = bytes.split(|b| *b == b'\n').next().unwrap_or_default();
        let first = std::str::from_utf8(first)
            .map_err(|_| io_err(path, "line 1: not a per-frame CSV (its first line is not text)"))?;
        let cols: Vec<&str> = first.trim_end_matches('\r').split(',').collect();
        if let Some(c) = REQUIRED_COLUMNS.iter().find(|c| !cols.contains(c)) {
            return Err(io_err(
                path,
                format!("line 1: not a per-frame CSV (its header has no column `{c}`)"),
            ));
        }
    }
    let mut torn = false;
    if !bytes.is_empty() && !bytes.ends_with(b"\n") {
        let keep = bytes.iter().rposition(|b| *b == b'\n').map(|i| i + 1).unwrap_or(0);
        if !drop_torn {
            let line = bytes[..keep].iter().filter(|b| **b == b'\n').count() + 1;
            return Err(io_err(
                path,
                format!(
                    "line {line}: torn row (the file ends without a line end, as a run killed while writing it \
                     leaves it; `pixtrack eval --resume` on its run folder repairs it)"
                ),
            ));
        }
        bytes.truncate(keep);
        torn = true;
    }
    if bytes.is_empty() {
        return Ok((Vec::new(), torn));
    }
    let mut rdr = csv::ReaderBuilder::new().flexible(true).from_reader(bytes.as_slice());
    let headers = rdr
        .headers()
        .map_err(|e| io_err(path, format!("line 1: not a per-frame CSV ({e})")))?
        .clone();
    if let Some(c) = REQUIRED_COLUMNS.iter().find(|c| !headers.iter().any(|h| h == **c)) {
        return Err(io_err(
            path,
            format!("line 1: not a per-frame CSV (its header has no column `{c}`)"),
        ));
    }
    let mut out = Vec::new();
    let mut seen: std::collections::HashMap<RecordKey, u64> = std::collections::HashMap::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            io_err(path, format!("line {line}: {e}"))
        })?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() != headers.len() {
            return Err(io_err(
                path,
                format!(
                    "line {line}: {} fields, the header has {} (a torn or foreign row)",
                    rec.len(),
                    headers.len()
                ),
            ));
        }
        let r: FrameRecord = rec
            .deserialize(Some(&headers))
            .map_err(|e| io_err(path, format!("line {line}: {}", deser_msg(&e, &headers))))?;
        if let Some((field, what)) = r.invalid_field() {
            return Err(io_err(path, format!("line {line}: field `{field}`: {what}")));
        }
        if let Some(first) = seen.insert(r.key(), line) {
            return Err(io_err(
                path,
                format!(
                    "line {line}: a second row for method {} mode {} video {} object {} frame {} (the first is line \
                     {first})",
                    r.method, r.mode, r.video, r.object, r.frame
                ),
            ));
        }
        out.push(r.complete());
    }
    Ok((out, torn))
}

/// A deserialisation error as "field `name`: what" where the field is known.
fn deser_msg(e: &csv::Error, headers: &csv::StringRecord) -> String {
    if let csv::ErrorKind::Deserialize { err, .. } = e.kind() {
        let field = err
            .field()
            .and_then(|i| headers.get(i as usize))
            .map(|h| format!("field `{h}`: "))
            .unwrap_or_default();
        return format!("{field}{}", err.kind());
    }
    e.to_string()
}

/// Reads the per-frame CSVs of `inputs` (as `pixtrack table` and `merge` take them) with [`read_records`] each, and
/// refuses the same file given twice, a file without rows, and a key found in two of them under the same recorded
/// protocol (runs of one clip under two protocols are different rows); errors name the files (and lines). Returns
/// each file's rows, in input order.
pub fn read_inputs(inputs: &[PathBuf]) -> Result<Vec<(PathBuf, Vec<FrameRecord>)>> {
    if inputs.is_empty() {
        return Err(HarnessError::Config("no per-frame CSV given".into()));
    }
    let mut out: Vec<(PathBuf, Vec<FrameRecord>)> = Vec::with_capacity(inputs.len());
    let mut canon: Vec<PathBuf> = Vec::new();
    let mut seen: std::collections::HashMap<(Option<String>, RecordKey), (usize, usize)> =
        std::collections::HashMap::new();
    for input in inputs {
        let csv = crate::provenance::frames_csv_of(input);
        if !csv.exists() {
            return Err(io_err(
                &csv,
                "no per-frame CSV there (expected a run folder with frames.csv, or a .csv / .csv.gz file)",
            ));
        }
        let c = std::fs::canonicalize(&csv).map_err(|e| io_err(&csv, e))?;
        if let Some(i) = canon.iter().position(|p| *p == c) {
            return Err(io_err(
                &csv,
                format!(
                    "given twice (also as {}): its rows would count twice",
                    out[i].0.display()
                ),
            ));
        }
        canon.push(c);
        let rows = read_records(&csv)?;
        if rows.is_empty() {
            return Err(io_err(&csv, "holds no row"));
        }
        let protocol = crate::run_protocol::read_protocol(&crate::provenance::run_dir_of(input))?
            .map(|p| crate::run_protocol::describe(&p));
        for (k, r) in rows.iter().enumerate() {
            if let Some((f, j)) = seen.insert((protocol.clone(), r.key()), (out.len(), k)) {
                return Err(io_err(
                    &csv,
                    format!(
                        "row {} (method {} mode {} video {} object {} frame {}) is also row {} of {}: overlapping runs \
                         or shards, or a copy",
                        k + 1,
                        r.method,
                        r.mode,
                        r.video,
                        r.object,
                        r.frame,
                        j + 1,
                        out[f].0.display()
                    ),
                ));
            }
        }
        out.push((csv, rows));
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
        let e = read_records(&p).unwrap_err().to_string();
        assert!(e.contains("frames.csv: line 4: torn row"), "{e}");
        let (rows, torn) = read_records_for_resume(&p).unwrap();
        assert!(torn);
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

//! RGB-D frames that reached the method without a single depth measurement (no depth file, or every pixel 0): such
//! a frame is tracked on colour alone although its row says `rgbd`. `pixtrack eval` warns about each one, and the
//! run folder counts them per track in [`FILE`], kept across `--resume` (a track tracked again replaces its
//! count) and summed by `pixtrack merge`; `summary.json` carries the count per (method, mode, object) as
//! `frames_without_depth`.
//!
//! [`FILE`] holds `{"frames_without_depth": {"<method> <mode> <video> <object>": n, …}}`; tracks with none are
//! left out, and a folder without the file has none.

use crate::error::{HarnessError, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// The file in a run folder.
pub const FILE: &str = "frames_without_depth.json";

/// Counts per track, keyed `"<method> <mode> <video> <object>"`.
pub type Counts = BTreeMap<String, usize>;

/// The key of one track.
pub fn key(method: &str, mode: &str, video: &str, object: &str) -> String {
    format!("{method} {mode} {video} {object}")
}

/// The counts recorded in `dir` (none when the file is missing).
pub fn read(dir: &Path) -> Result<Counts> {
    let path = dir.join(FILE);
    if !path.exists() {
        return Ok(Counts::new());
    }
    crate::records::require_regular(&path)?;
    let bad = |e: String| HarnessError::Config(format!("{}: {e}", path.display()));
    let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON ({e})")))?;
    serde_json::from_value(v.get("frames_without_depth").cloned().unwrap_or_default())
        .map_err(|e| bad(format!("field `frames_without_depth`: {e}")))
}

/// Writes `counts` into `dir` (through a temporary file and a rename); no file when there are none.
pub fn write(dir: &Path, counts: &Counts) -> Result<()> {
    let path = dir.join(FILE);
    let err = |e: std::io::Error| HarnessError::Config(format!("{}: {e}", path.display()));
    if counts.is_empty() {
        return match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(err(e)),
            _ => Ok(()),
        };
    }
    let tmp = dir.join(format!("{FILE}.tmp"));
    let text = serde_json::to_string_pretty(&serde_json::json!({ "frames_without_depth": counts }))
        .map_err(|e| HarnessError::Config(e.to_string()))?;
    std::fs::write(&tmp, text + "\n").map_err(err)?;
    std::fs::rename(&tmp, &path).map_err(err)
}

/// The total of `counts` over the tracks of (method, mode, object).
pub fn total_of(counts: &Counts, method: &str, mode: &str, object: &str) -> usize {
    counts
        .iter()
        .filter(|(k, _)| {
            let p: Vec<&str> = k.split(' ').collect();
            p.len() == 4 && p[0] == method && p[1] == mode && p[3] == object
        })
        .map(|(_, n)| n)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_round_trip_and_sum_per_object() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read(dir.path()).unwrap().is_empty());
        let mut c = Counts::new();
        c.insert(key("pixtrack", "rgbd", "0050", "003_cracker_box"), 2);
        c.insert(key("pixtrack", "rgbd", "0054", "003_cracker_box"), 3);
        c.insert(key("pixtrack", "rgbd", "0054", "004_sugar_box"), 1);
        write(dir.path(), &c).unwrap();
        let back = read(dir.path()).unwrap();
        assert_eq!(back, c);
        assert_eq!(total_of(&back, "pixtrack", "rgbd", "003_cracker_box"), 5);
        assert_eq!(total_of(&back, "pixtrack", "rgb", "003_cracker_box"), 0);
        write(dir.path(), &Counts::new()).unwrap();
        assert!(!dir.path().join(FILE).exists());
    }
}

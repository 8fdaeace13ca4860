//! Which frames the runs behind a table were tracked on — the real YCB-Video frames or a digital twin of them — for
//! the one line every table prints about it, so that no twin number is read as a real one.
//!
//! `pixtrack eval` records its data in the run folder's `data.json` ([`DATA_FILE`]): real frames, or a twin (a
//! dataset root holding `twin_config/<video>.json`, written by `render_scripts.twin`), with the twin's variant
//! (its `twin_config` field `variant`; twins without one are the ideal twin). `pixtrack merge` writes the inputs'
//! common data there and refuses to merge runs made on different data. A folder without `data.json` falls back to
//! its `config.json`'s `dataset` (when that folder still exists), else it is "not recorded".

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file a run folder records its data in.
pub const DATA_FILE: &str = "data.json";

/// What a run was tracked on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunData {
    /// `real` (the dataset's own frames) or `twin` (frames rendered from the meshes at the dataset's GT).
    pub kind: DataKind,
    /// The twin's variant (`ideal` unless its `twin_config` names another); `None` for real frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// The dataset root as the run was given it.
    pub dataset: String,
}

/// Real frames or a twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DataKind {
    /// The dataset's own frames.
    Real,
    /// A digital twin.
    Twin,
}

fn data_error(path: &Path, what: impl std::fmt::Display) -> crate::HarnessError {
    crate::HarnessError::Config(format!("{}: {what}", path.display()))
}

/// The data of `dataset` for the tracks of `videos`: a twin when any of the videos has a `twin_config`, else real.
pub fn of_dataset(dataset: &Path, videos: &[&str]) -> crate::Result<RunData> {
    let configs: Vec<PathBuf> = videos
        .iter()
        .map(|v| dataset.join("twin_config").join(format!("{v}.json")))
        .filter(|p| p.is_file())
        .collect();
    let Some(first) = configs.first() else {
        return Ok(RunData {
            kind: DataKind::Real,
            variant: None,
            dataset: dataset.display().to_string(),
        });
    };
    let text = std::fs::read_to_string(first).map_err(|e| data_error(first, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| data_error(first, format!("not JSON: {e}")))?;
    let variant = match v.get("variant") {
        None => "ideal".to_string(),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(other) => return Err(data_error(first, format!("field `variant`: {other} is not a string"))),
    };
    Ok(RunData {
        kind: DataKind::Twin,
        variant: Some(variant),
        dataset: dataset.display().to_string(),
    })
}

/// Writes `data.json` into `dir`.
pub fn write_data(dir: &Path, d: &RunData) -> crate::Result<()> {
    let file = dir.join(DATA_FILE);
    let text = serde_json::to_string_pretty(d).map_err(|e| data_error(&file, e))?;
    std::fs::write(&file, text).map_err(|e| data_error(&file, e))
}

/// The data run folder `dir` records: its `data.json`, else what its `config.json`'s `dataset` holds today (when
/// that folder exists); `None` when neither says.
pub fn read_data(dir: &Path) -> crate::Result<Option<RunData>> {
    let file = dir.join(DATA_FILE);
    if file.exists() {
        let text = std::fs::read_to_string(&file).map_err(|e| data_error(&file, e))?;
        return serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| data_error(&file, format!("not a data record: {e}")));
    }
    let config = dir.join("config.json");
    if !config.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&config).map_err(|e| data_error(&config, e))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| data_error(&config, format!("not JSON: {e}")))?;
    let Some(dataset) = v.get("dataset").and_then(|d| d.as_str()) else {
        return Ok(None);
    };
    let root = Path::new(dataset);
    if !root.is_dir() {
        return Ok(None);
    }
    let videos: Vec<&str> = v
        .get("jobs")
        .and_then(|j| j.as_array())
        .map(|a| a.iter().filter_map(|j| j.get("video")?.as_str()).collect())
        .unwrap_or_default();
    of_dataset(root, &videos).map(Some)
}

/// The data in words: "real YCB-Video frames (`../shared/ycb`)" or "digital twin `work/twin` (ideal)".
pub fn describe(d: &RunData) -> String {
    match d.kind {
        DataKind::Real => format!("real YCB-Video frames (`{}`)", d.dataset),
        DataKind::Twin => format!(
            "digital twin `{}` ({}: rendered from the YCB meshes at the dataset's GT)",
            d.dataset,
            d.variant.as_deref().unwrap_or("ideal")
        ),
    }
}

/// One line naming the data of the runs whose per-frame CSVs (or run folders) are `inputs`, each with its number of
/// runs, e.g. "Data: real YCB-Video frames (`../shared/ycb`) (10 runs)."
pub fn data_line(inputs: &[PathBuf]) -> crate::Result<String> {
    let mut dirs: Vec<PathBuf> = inputs.iter().map(|i| crate::provenance::run_dir_of(i)).collect();
    dirs.sort();
    dirs.dedup();
    let mut by: BTreeMap<String, usize> = BTreeMap::new();
    let mut unrecorded = 0;
    for d in &dirs {
        match read_data(d)? {
            Some(x) => *by.entry(describe(&x)).or_default() += 1,
            None => unrecorded += 1,
        }
    }
    let runs = |n: usize| format!("{n} run{}", if n == 1 { "" } else { "s" });
    let mut parts: Vec<String> = by.iter().map(|(d, n)| format!("{d} ({})", runs(*n))).collect();
    if unrecorded > 0 {
        parts.push(format!("not recorded ({})", runs(unrecorded)));
    }
    Ok(format!("Data: {}.", parts.join("; and ")))
}

/// The data every input of a merge shares (`None` when none records it); an error naming two folders when one was
/// tracked on real frames and another on a twin (or on another twin variant).
pub fn common_data(inputs: &[PathBuf]) -> crate::Result<Option<RunData>> {
    let mut seen: Option<(PathBuf, RunData)> = None;
    for i in inputs {
        let dir = crate::provenance::run_dir_of(i);
        let Some(d) = read_data(&dir)? else { continue };
        match &seen {
            None => seen = Some((dir, d)),
            Some((d0, x0)) => {
                if (x0.kind, &x0.variant) != (d.kind, &d.variant) {
                    return Err(crate::HarnessError::Config(format!(
                        "{} and {}: the runs were tracked on different data ({} / {}); merge runs of one kind",
                        d0.display(),
                        dir.display(),
                        describe(x0),
                        describe(&d)
                    )));
                }
            }
        }
    }
    Ok(seen.map(|(_, d)| d))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn twin_root(dir: &Path, video: &str, variant: Option<&str>) {
        std::fs::create_dir_all(dir.join("twin_config")).unwrap();
        let mut cfg = serde_json::json!({"video": video});
        if let Some(v) = variant {
            cfg["variant"] = serde_json::json!(v);
        }
        std::fs::write(dir.join("twin_config").join(format!("{video}.json")), cfg.to_string()).unwrap();
    }

    #[test]
    fn a_dataset_with_twin_configs_is_a_twin_and_one_without_is_real() {
        let t = tempfile::tempdir().unwrap();
        let twin = t.path().join("twin");
        twin_root(&twin, "0050", None);
        let d = of_dataset(&twin, &["0050"]).unwrap();
        assert_eq!((d.kind, d.variant.as_deref()), (DataKind::Twin, Some("ideal")));
        let cal = t.path().join("cal");
        twin_root(&cal, "0001", Some("calibrated"));
        assert_eq!(
            of_dataset(&cal, &["0001"]).unwrap().variant.as_deref(),
            Some("calibrated")
        );
        let real = t.path().join("real");
        std::fs::create_dir_all(&real).unwrap();
        assert_eq!(of_dataset(&real, &["0001"]).unwrap().kind, DataKind::Real);
        std::fs::write(cal.join("twin_config/0002.json"), r#"{"variant": 3}"#).unwrap();
        let e = of_dataset(&cal, &["0002"]).unwrap_err().to_string();
        assert!(e.contains("0002.json") && e.contains("variant"), "{e}");
    }

    #[test]
    fn the_line_names_each_kind_and_merges_refuse_mixed_data() {
        let t = tempfile::tempdir().unwrap();
        let (a, b, c) = (t.path().join("a"), t.path().join("b"), t.path().join("c"));
        for d in [&a, &b, &c] {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join("frames.csv"), "").unwrap();
        }
        let real = RunData {
            kind: DataKind::Real,
            variant: None,
            dataset: "../shared/ycb".into(),
        };
        let twin = RunData {
            kind: DataKind::Twin,
            variant: Some("ideal".into()),
            dataset: "work/twin".into(),
        };
        write_data(&a, &real).unwrap();
        write_data(&b, &twin).unwrap();
        let line = data_line(&[a.clone(), b.clone(), c.clone()]).unwrap();
        assert!(
            line.contains("real YCB-Video frames (`../shared/ycb`) (1 run)"),
            "{line}"
        );
        assert!(line.contains("digital twin `work/twin` (ideal"), "{line}");
        assert!(line.contains("not recorded (1 run)"), "{line}");
        let e = common_data(&[a.clone(), b.clone()]).unwrap_err().to_string();
        assert!(e.contains("different data"), "{e}");
        assert_eq!(common_data(&[a.clone(), c]).unwrap(), Some(real));
    }
}

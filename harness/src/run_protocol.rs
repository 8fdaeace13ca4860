//! Which evaluation protocol the runs behind a table used — oracle relocalisation or the honest run without it,
//! and the failure thresholds — read from each run folder, for the one line a table prints about it.
//!
//! `pixtrack eval` records the protocol in its `config.json` (field `protocol`); `pixtrack merge`, whose output
//! is no eval run, writes the inputs' common protocol to `protocol.json`. A folder with neither is reported as
//! "not recorded".

use crate::protocol::{ProtocolConfig, Reloc};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file `pixtrack merge` writes: the protocol its inputs shared.
pub const PROTOCOL_FILE: &str = "protocol.json";

fn config_error(path: &Path, what: impl std::fmt::Display) -> crate::HarnessError {
    crate::HarnessError::Config(format!("{}: {what}", path.display()))
}

/// The protocol run folder `dir` records: its `config.json`'s `protocol`, else its `protocol.json`; `None` when it
/// has neither file. A file that is not JSON, or a `config.json` without a usable `protocol`, is an error naming
/// the file and field.
pub fn read_protocol(dir: &Path) -> crate::Result<Option<ProtocolConfig>> {
    let config = dir.join("config.json");
    if config.exists() {
        let text = std::fs::read_to_string(&config).map_err(|e| config_error(&config, e))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| config_error(&config, format!("not JSON: {e}")))?;
        let p = v
            .get("protocol")
            .ok_or_else(|| config_error(&config, "field `protocol` is missing"))?;
        return serde_json::from_value(p.clone())
            .map(Some)
            .map_err(|e| config_error(&config, format!("field `protocol`: {e}")));
    }
    let file = dir.join(PROTOCOL_FILE);
    if file.exists() {
        let text = std::fs::read_to_string(&file).map_err(|e| config_error(&file, e))?;
        return serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| config_error(&file, format!("not a protocol: {e}")));
    }
    Ok(None)
}

/// Writes `protocol.json` into `dir`.
pub fn write_protocol(dir: &Path, p: &ProtocolConfig) -> crate::Result<()> {
    let file = dir.join(PROTOCOL_FILE);
    let text = serde_json::to_string_pretty(p).map_err(|e| config_error(&file, e))?;
    std::fs::write(&file, text).map_err(|e| config_error(&file, e))
}

/// The protocol in words, e.g. "GT start; oracle relocalisation: a frame more than 10 cm or 10° off fails and
/// the next frame restarts from the GT".
pub fn describe(p: &ProtocolConfig) -> String {
    let limits = format!(
        "a frame more than {} cm or {}° off fails",
        fmt_num(p.max_trans_m * 100.0),
        fmt_num(p.max_rot_deg)
    );
    match p.reloc {
        Reloc::Oracle => format!("GT start; oracle relocalisation: {limits} and the next frame restarts from the GT"),
        Reloc::None => format!("GT start; no relocalisation (the honest run): {limits}, and nothing is ever reset"),
    }
}

fn fmt_num(x: f64) -> String {
    let s = format!("{x:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// One line naming the protocol of the runs whose per-frame CSVs (or run folders) are `inputs`: each protocol
/// with the number of runs that used it, and how many record none.
pub fn protocol_line(inputs: &[PathBuf]) -> crate::Result<String> {
    let mut dirs: Vec<PathBuf> = inputs.iter().map(|i| crate::provenance::run_dir_of(i)).collect();
    dirs.sort();
    dirs.dedup();
    let mut by_protocol: BTreeMap<String, usize> = BTreeMap::new();
    let mut unrecorded = 0;
    for d in &dirs {
        match read_protocol(d)? {
            Some(p) => *by_protocol.entry(describe(&p)).or_default() += 1,
            None => unrecorded += 1,
        }
    }
    let runs = |n: usize| format!("{n} run{}", if n == 1 { "" } else { "s" });
    let mut parts: Vec<String> = by_protocol.iter().map(|(d, n)| format!("{d} ({})", runs(*n))).collect();
    if unrecorded > 0 {
        parts.push(format!("not recorded ({})", runs(unrecorded)));
    }
    Ok(format!("Protocol: {}.", parts.join("; and ")))
}

/// The protocol every input of a merge shares (`None` when none records one); an error naming two folders when
/// they differ, since rows scored under different protocols do not belong in one run.
pub fn common_protocol(inputs: &[PathBuf]) -> crate::Result<Option<ProtocolConfig>> {
    let mut seen: Option<(PathBuf, ProtocolConfig)> = None;
    for i in inputs {
        let dir = crate::provenance::run_dir_of(i);
        let Some(p) = read_protocol(&dir)? else { continue };
        match &seen {
            None => seen = Some((dir, p)),
            Some((d0, p0)) => {
                if *p0 != p {
                    return Err(crate::HarnessError::Config(format!(
                        "{} and {}: the runs used different protocols ({} / {}); merge runs of one protocol",
                        d0.display(),
                        dir.display(),
                        describe(p0),
                        describe(&p)
                    )));
                }
            }
        }
    }
    Ok(seen.map(|(_, p)| p))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_with(dir: &Path, reloc: &str) {
        std::fs::create_dir_all(dir).unwrap();
        let cfg = serde_json::json!({
            "dataset": "work/twin", "jobs": [], "mode": "rgb",
            "protocol": {"max_trans_m": 0.1, "max_rot_deg": 10.0, "reloc": reloc},
            "frames": null, "out_csv": dir.join("frames.csv"), "method": "hold", "resume": false
        });
        std::fs::write(dir.join("config.json"), cfg.to_string()).unwrap();
        std::fs::write(dir.join("frames.csv"), "").unwrap();
    }

    #[test]
    fn the_line_counts_runs_per_protocol_and_the_unrecorded() {
        let t = tempfile::tempdir().unwrap();
        let (a, b, c, d) = (
            t.path().join("a"),
            t.path().join("b"),
            t.path().join("c"),
            t.path().join("d"),
        );
        run_with(&a, "oracle");
        run_with(&b, "oracle");
        run_with(&c, "none");
        std::fs::create_dir_all(&d).unwrap();
        let csvs: Vec<PathBuf> = [&a, &b, &c, &d].iter().map(|x| x.join("frames.csv")).collect();
        let line = protocol_line(&csvs).unwrap();
        assert!(
            line.contains("oracle relocalisation: a frame more than 10 cm or 10° off fails and the next frame restarts from the GT (2 runs)"),
            "{line}"
        );
        assert!(line.contains("no relocalisation (the honest run)"), "{line}");
        assert!(line.contains("(1 run)"), "{line}");
        assert!(line.contains("not recorded (1 run)"), "{line}");
        assert_eq!(
            protocol_line(&csvs[..1]).unwrap(),
            "Protocol: GT start; oracle relocalisation: a frame more than 10 cm or 10° off fails and the next frame \
             restarts from the GT (1 run)."
        );
    }

    #[test]
    fn merge_inputs_must_share_a_protocol_and_it_is_kept() {
        let t = tempfile::tempdir().unwrap();
        let (a, b, c) = (t.path().join("a"), t.path().join("b"), t.path().join("c"));
        run_with(&a, "none");
        run_with(&b, "none");
        run_with(&c, "oracle");
        let p = common_protocol(&[a.clone(), b.clone()]).unwrap().unwrap();
        assert_eq!(p.reloc, Reloc::None);
        let e = common_protocol(&[a.clone(), c.clone()]).unwrap_err().to_string();
        assert!(
            e.contains("different protocols") && e.contains(&c.display().to_string()),
            "{e}"
        );
        // the merged folder's protocol.json is read back like a run's config.json
        let m = t.path().join("m");
        std::fs::create_dir_all(&m).unwrap();
        write_protocol(&m, &p).unwrap();
        assert_eq!(read_protocol(&m).unwrap().unwrap().reloc, Reloc::None);
    }

    #[test]
    fn a_config_without_a_protocol_is_refused_naming_file_and_field() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("config.json"), "{\"mode\": \"rgb\"}").unwrap();
        let e = read_protocol(t.path()).unwrap_err().to_string();
        assert!(e.contains("config.json") && e.contains("`protocol`"), "{e}");
    }

    #[test]
    fn thresholds_are_written_as_set() {
        let p = ProtocolConfig {
            max_trans_m: 0.05,
            max_rot_deg: 7.5,
            reloc: Reloc::Oracle,
        };
        assert!(describe(&p).contains("5 cm or 7.5°"), "{}", describe(&p));
    }
}

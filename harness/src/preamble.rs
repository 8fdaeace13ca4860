//! The lines every table and report opens with, so that none can be read out of its context: the data the runs were
//! tracked on (real frames or which twin), the protocol, the code, how many rows it holds and how many of them
//! failed (and why), and which ADD-S is meant.
//!
//! [`title_suffix`] gives the short form for a title: "real frames, no relocalisation", "ideal twin, oracle
//! relocalisation", or "mixed data" / "mixed protocols" where the runs differ.

use crate::records::FrameRecord;
use crate::run_data::{read_data, DataKind};
use crate::run_protocol::read_protocol;
use std::collections::BTreeSet;
use std::path::PathBuf;

/// Which ADD-S the tables use, in one sentence.
pub const ADDS_DEFINITION: &str = "ADD-S: for each point at the GT pose, the distance to the nearest point at the \
estimate, averaged (bop_toolkit `adi`, the YCB-Video toolbox); ADD(-S) columns score 024_bowl, 036_wood_block, \
051_large_clamp, 052_extra_large_clamp and 061_foam_brick by ADD-S and every other object by ADD.";

/// "N rows, k failed (a beyond the failure thresholds, b the tracker could not refine)."
pub fn rows_line(records: &[FrameRecord]) -> String {
    let failed: Vec<&FrameRecord> = records
        .iter()
        .filter(|r| r.status == crate::protocol::Status::Failed)
        .collect();
    let tracker = failed
        .iter()
        .filter(|r| !r.reason.is_empty() && r.reason != crate::protocol::REASON_THRESHOLDS)
        .count();
    let mut line = format!(
        "Rows: {} frames, {} failed ({} beyond the failure thresholds, {} the tracker could not refine)",
        records.len(),
        failed.len(),
        failed.len() - tracker,
        tracker
    );
    // the tracker's reasons, grouped by their wording with the numbers in them left out
    let mut reasons: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
    for r in failed
        .iter()
        .filter(|r| !r.reason.is_empty() && r.reason != crate::protocol::REASON_THRESHOLDS)
    {
        let mut key = String::new();
        for c in r.reason.chars() {
            if c.is_ascii_digit() || c == '.' && key.ends_with('#') {
                if !key.ends_with('#') {
                    key.push('#');
                }
            } else {
                key.push(c);
            }
        }
        *reasons.entry(key).or_default() += 1;
    }
    if !reasons.is_empty() {
        let mut by_count: Vec<(&String, &usize)> = reasons.iter().collect();
        by_count.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let shown: Vec<String> = by_count.iter().take(4).map(|(k, n)| format!("{k} ({n})")).collect();
        line.push_str(&format!("; the tracker's reasons (# = a number): {}", shown.join("; ")));
        if by_count.len() > 4 {
            line.push_str(&format!(" and {} more", by_count.len() - 4));
        }
    }
    line.push('.');
    line
}

/// The preamble: the data, protocol and code lines of the runs behind `csvs`, the rows line of `records`, and the
/// ADD-S definition, as Markdown paragraphs.
pub fn preamble(csvs: &[PathBuf], records: &[FrameRecord]) -> crate::Result<String> {
    Ok(format!(
        "{}\n\n{}\n\n{}\n\n{}\n\n{}",
        crate::run_data::data_line(csvs)?,
        crate::run_protocol::protocol_line(csvs)?,
        crate::provenance::runs_line(csvs)?,
        rows_line(records),
        ADDS_DEFINITION
    ))
}

/// The short context for a title: "real frames" / "<variant> twin" / "mixed data", then the protocol.
pub fn title_suffix(csvs: &[PathBuf]) -> crate::Result<String> {
    let (data, protocol) = title_parts(csvs)?;
    Ok(format!("{data}, {protocol}"))
}

/// [`title_suffix`]'s two parts: the data and the protocol.
pub fn title_parts(csvs: &[PathBuf]) -> crate::Result<(String, String)> {
    let mut dirs: Vec<PathBuf> = csvs.iter().map(|i| crate::provenance::run_dir_of(i)).collect();
    dirs.sort();
    dirs.dedup();
    let mut data = BTreeSet::new();
    let mut protocols = BTreeSet::new();
    for d in &dirs {
        data.insert(match read_data(d)? {
            Some(x) if x.kind == DataKind::Real => "real frames".to_string(),
            Some(x) => format!("{} twin", x.variant.as_deref().unwrap_or("ideal")),
            None => "data not recorded".to_string(),
        });
        protocols.insert(match read_protocol(d)? {
            Some(p) if p.reloc == crate::protocol::Reloc::Oracle => "oracle relocalisation",
            Some(_) => "no relocalisation",
            None => "protocol not recorded",
        });
    }
    let one = |s: BTreeSet<String>, mixed: &str| {
        if s.len() == 1 {
            s.into_iter().next().unwrap_or_default()
        } else {
            mixed.to_string()
        }
    };
    Ok((
        one(data, "mixed data"),
        one(protocols.into_iter().map(String::from).collect(), "mixed protocols"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Status, REASON_THRESHOLDS};

    fn rec(status: Status, reason: &str) -> FrameRecord {
        FrameRecord {
            method: "m".into(),
            mode: "rgb".into(),
            video: "0001".into(),
            frame: 1,
            object: "o".into(),
            status,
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
            reason: reason.into(),
            prj_px: None,
            along_ray_mm: None,
            across_ray_mm: None,
        }
    }

    #[test]
    fn the_rows_line_counts_failures_by_cause_and_names_the_trackers_reasons() {
        let rows = vec![
            rec(Status::Ok, ""),
            rec(Status::Failed, REASON_THRESHOLDS),
            rec(Status::Failed, "refine: no level ran (stride 4: 3 valid points)"),
            rec(Status::Failed, "refine: no level ran (stride 4: 3 valid points)"),
        ];
        let l = rows_line(&rows);
        assert!(
            l.starts_with("Rows: 4 frames, 3 failed (1 beyond the failure thresholds, 2 the tracker could not refine)"),
            "{l}"
        );
        assert!(l.contains("refine: no level ran (stride #: # valid points) (2)"), "{l}");
        assert_eq!(
            rows_line(&rows[..1]),
            "Rows: 1 frames, 0 failed (0 beyond the failure thresholds, 0 the tracker could not refine)."
        );
    }

    #[test]
    fn the_title_names_the_data_and_protocol_or_says_they_are_mixed() {
        let t = tempfile::tempdir().unwrap();
        let mk = |name: &str, kind: DataKind, reloc: &str| {
            let d = t.path().join(name);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("frames.csv"), "").unwrap();
            let p = serde_json::json!({"max_trans_m": 0.1, "max_rot_deg": 10.0, "reloc": reloc});
            std::fs::write(d.join(crate::run_protocol::PROTOCOL_FILE), p.to_string()).unwrap();
            let data = crate::run_data::RunData {
                kind,
                variant: (kind == DataKind::Twin).then(|| "ideal".into()),
                dataset: "x".into(),
            };
            crate::run_data::write_data(&d, &data).unwrap();
            d
        };
        let a = mk("a", DataKind::Real, "none");
        let b = mk("b", DataKind::Twin, "oracle");
        assert_eq!(title_suffix(&[a.clone()]).unwrap(), "real frames, no relocalisation");
        assert_eq!(title_suffix(&[b.clone()]).unwrap(), "ideal twin, oracle relocalisation");
        assert_eq!(title_suffix(&[a, b]).unwrap(), "mixed data, mixed protocols");
    }
}

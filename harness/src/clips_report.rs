//! The per-clip report (`pixtrack table --clips`, `results/real.md`): every method × mode × clip-object of a set
//! of runs, one section per protocol, each with an overview (per method and mode, the mean over its clip-objects)
//! and the per-clip table, after the preamble that says what the rows are (data, protocol, code, failures, which
//! ADD-S). Its numbers are a pure function of the per-frame CSVs it is given.

use crate::records::{read_records, FrameRecord};
use crate::summary::{summarize_clips, Summary};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The methods in the order the report lists them; others follow alphabetically.
pub const METHOD_ORDER: [&str; 6] = ["pixtrack", "pixtrack+mesh-template", "keyframes", "icp", "pnp", "hold"];

/// The report as Markdown, and every per-clip summary as CSV (with a `protocol` column).
pub struct ClipsReport {
    /// `results/real.md`'s text.
    pub markdown: String,
    /// One row per protocol, method, mode, video and object.
    pub csv: String,
}

/// Builds the report of the runs whose per-frame CSVs are `csvs` (each in its run folder, or a merged folder with
/// `protocol.json`); `title` heads it, `notes` are paragraphs after the preamble (how it was made).
pub fn clips_report(
    csvs: &[PathBuf],
    diameter_mm: &dyn Fn(&str) -> Option<f64>,
    title: &str,
    notes: &[String],
) -> crate::Result<ClipsReport> {
    // inputs grouped by protocol, in a fixed order: the honest run first
    let mut groups: BTreeMap<(u8, String), (Vec<PathBuf>, Vec<FrameRecord>)> = BTreeMap::new();
    let mut all = Vec::new();
    for c in csvs {
        let dir = crate::provenance::run_dir_of(c);
        let (rank, name) = match crate::run_protocol::read_protocol(&dir)? {
            Some(p) => (
                if p.reloc == crate::protocol::Reloc::None { 0 } else { 1 },
                crate::run_protocol::describe(&p),
            ),
            None => (2, "protocol not recorded".to_string()),
        };
        let rows = read_records(c)?;
        all.extend(rows.iter().cloned());
        let g = groups.entry((rank, name)).or_default();
        g.0.push(c.clone());
        g.1.extend(rows);
    }
    let (data, protocol) = crate::preamble::title_parts(csvs)?;
    let protocols = if groups.len() > 1 {
        "one section per protocol".to_string()
    } else {
        protocol
    };
    let mut md = format!(
        "# {title} — {data}, {protocols}\n\n{}\n\n",
        crate::preamble::preamble(csvs, &all)?
    );
    for n in notes {
        md.push_str(n);
        md.push_str("\n\n");
    }
    md.push_str(
        "Columns: ADD(-S) / ADD-S = fraction of frames below 15 % / 20 % of the object diameter; AUC over 0–10 cm; \
         PRJ = mean 2D reprojection error of the evaluation points (px), PRJ-AUC over 0–10 px; failed = frames more \
         than 10 cm or 10° off, or that the tracker could not refine (those in brackets); every failed frame counts \
         as a miss, and as infinite in the medians; jitter = RMS second difference of the translation error; fps = \
         frames / total step time.\n\n",
    );
    let mut csv = String::new();
    for ((_, protocol), (_, rows)) in &groups {
        let merged = crate::records::merge_records(rows.clone())?;
        let s: Vec<Summary> = summarize_clips(&merged, diameter_mm);
        md.push_str(&format!("## Protocol: {protocol}\n\n"));
        md.push_str(&crate::table::clips_overview_md(&s, &METHOD_ORDER));
        md.push('\n');
        md.push_str(&crate::table::clips_table_md(&s, &METHOD_ORDER));
        md.push('\n');
        let table = crate::table::summaries_csv(&s);
        let mut lines = table.lines();
        if csv.is_empty() {
            csv.push_str(&format!("protocol,{}\n", lines.next().unwrap_or_default()));
        } else {
            lines.next();
        }
        for l in lines {
            csv.push_str(&format!("\"{protocol}\",{l}\n"));
        }
    }
    Ok(ClipsReport { markdown: md, csv })
}

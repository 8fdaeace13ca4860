//! `pixtrack merge`: combines the outputs of `pixtrack eval --shard i/N` jobs (or of separate runs) into one run
//! folder — the merged per-frame CSV, `summary.json`, the BOP results CSV per method, the builds that tracked the inputs
//! (`code.json`), the protocol they were scored under (`protocol.json`) and the data they were tracked on
//! (`data.json`; inputs of different protocols, or of real frames and a twin, are refused) — what one unsharded `pixtrack eval` would have written, so `pixtrack table` and `pixtrack nightly` take
//! it unchanged.

use anyhow::{bail, Context};
use datasets::models::ModelFrames;
use datasets::root::YcbRoot;
use harness::records::FrameRecord;
use std::path::{Path, PathBuf};

/// Arguments of `pixtrack merge`.
#[derive(clap::Args)]
pub struct Args {
    /// Shard outputs: run folders (their frames.csv is read) or per-frame CSV files (.csv or .csv.gz).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Folder for the merged frames.csv, summary.json and BOP CSV(s).
    #[arg(long)]
    pub out: PathBuf,
    /// YCB root (diameters and model frames). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
}

/// Writes what a finished run leaves beside its frames.csv: `summary.json` and one BOP results CSV per method.
/// Returns the summaries.
pub fn write_run_outputs(
    out: &Path,
    records: &[FrameRecord],
    frames: Option<&ModelFrames>,
) -> anyhow::Result<Vec<harness::summary::Summary>> {
    let diam = |o: &str| frames.and_then(|f| f.get(o).ok()).map(|x| x.bop_diameter_mm);
    let summaries = harness::summary::summarize(records, &diam);
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&summaries)?)
        .with_context(|| format!("{}", out.join("summary.json").display()))?;
    if let Some(f) = frames {
        let methods: std::collections::BTreeSet<&str> = records.iter().map(|r| r.method.as_str()).collect();
        for m in methods {
            let rows: Vec<FrameRecord> = records.iter().filter(|r| r.method == m).cloned().collect();
            let name = datasets::bop::results_file_name(m, "ycbv", "test");
            harness::bop_export::write_bop_csv(&out.join(name), &rows, f)?;
        }
    }
    Ok(summaries)
}

/// Merges the shards.
pub fn run(args: Args) -> anyhow::Result<()> {
    let frames = YcbRoot::discover(args.ycb_root.as_deref())?.model_frames().ok();
    let mut rows = Vec::new();
    for input in &args.inputs {
        let csv = harness::provenance::frames_csv_of(input);
        if !csv.exists() {
            bail!(
                "{}: no per-frame CSV there (expected a run folder with frames.csv, or a CSV)",
                csv.display()
            );
        }
        rows.extend(harness::records::read_records(&csv)?);
    }
    let merged = harness::records::merge_records(rows)?;
    // The builds that tracked the inputs (their folders' code.json), each once, in input order.
    let mut builds = Vec::new();
    for input in &args.inputs {
        let dir = harness::provenance::run_dir_of(input);
        for b in harness::provenance::read_run(&dir)?
            .map(|rc| rc.builds)
            .unwrap_or_default()
        {
            if !builds.contains(&b) {
                builds.push(b);
            }
        }
    }
    // The protocol the inputs were scored under (their config.json), which they must share.
    let protocol = harness::run_protocol::common_protocol(&args.inputs)?;
    // The data they were tracked on (their data.json), which they must share too.
    let data = harness::run_data::common_data(&args.inputs)?;
    let out_csv = args.out.join("frames.csv");
    if out_csv.exists() {
        bail!("{}: exists; merge into a new folder", out_csv.display());
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let mut w = harness::records::RecordWriter::append(&out_csv)?;
    for r in &merged {
        w.write(r)?;
    }
    let summaries = write_run_outputs(&args.out, &merged, frames.as_ref())?;
    if !builds.is_empty() {
        harness::provenance::write_run(&args.out, &harness::provenance::RunCode { builds })?;
    }
    if let Some(p) = &protocol {
        harness::run_protocol::write_protocol(&args.out, p)?;
    }
    if let Some(d) = &data {
        harness::run_data::write_data(&args.out, d)?;
    }
    eprintln!(
        "{} rows from {} inputs merged into {}",
        merged.len(),
        args.inputs.len(),
        out_csv.display()
    );
    print!("{}", harness::table::detail_table_md(&summaries));
    Ok(())
}

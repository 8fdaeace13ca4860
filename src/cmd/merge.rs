//! `pixtrack merge`: combines the outputs of `pixtrack eval --shard i/N` jobs (or of separate runs) into one run
//! folder — the merged per-frame CSV, `summary.json`, the BOP results CSV per method, the builds that tracked the inputs
//! (`code.json`), the protocol they were scored under (`protocol.json`) and the data they were tracked on
//! (`data.json`; inputs of different protocols, or of real frames and a twin, are refused) — what one unsharded `pixtrack eval` would have written, so `pixtrack table` and `pixtrack nightly` take
//! it unchanged. Its inputs are checked first ([`harness::records::read_inputs`]): the same file twice, an empty
//! one, a torn or implausible row, or a key found in two inputs is a one-line error naming the file and line.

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

/// Writes what a finished run leaves beside its frames.csv: `summary.json` (with each summary's
/// `frames_without_depth` from `depth`, the RGB-D frames it tracked without a depth measurement) and one BOP results
/// CSV per method. Returns the summaries.
pub fn write_run_outputs(
    out: &Path,
    records: &[FrameRecord],
    frames: Option<&ModelFrames>,
    depth: &harness::depth_gaps::Counts,
) -> anyhow::Result<Vec<harness::summary::Summary>> {
    let diam = |o: &str| frames.and_then(|f| f.get(o).ok()).map(|x| x.bop_diameter_mm);
    let summaries = harness::summary::summarize(records, &diam);
    let mut json = serde_json::to_value(&summaries)?;
    if let Some(list) = json.as_array_mut() {
        for (v, s) in list.iter_mut().zip(&summaries) {
            v["frames_without_depth"] = harness::depth_gaps::total_of(depth, &s.method, &s.mode, &s.object).into();
        }
    }
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&json)?)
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

/// The end-of-run lines about rows that are not what they seem: frames the tracker could not refine (failed with
/// its reason) and RGB-D frames without depth; empty when there are none.
pub fn warnings(records: &[FrameRecord], depth: &harness::depth_gaps::Counts, out: &Path) -> Vec<String> {
    let mut lines = Vec::new();
    let tracker = records
        .iter()
        .filter(|r| {
            r.status == harness::protocol::Status::Failed
                && !r.reason.is_empty()
                && r.reason != harness::protocol::REASON_THRESHOLDS
        })
        .count();
    if tracker > 0 {
        lines.push(format!(
            "warning: {tracker} of {} rows failed because the tracker could not estimate them (the `reason` column of \
             {}; `tracker_failures` in summary.json). {}",
            records.len(),
            out.join("frames.csv").display(),
            harness::preamble::rows_line(records)
        ));
    }
    let no_depth: usize = depth.values().sum();
    if no_depth > 0 {
        lines.push(format!(
            "warning: {no_depth} RGB-D frames had no depth measurement and were tracked on colour alone ({}; \
             `frames_without_depth` in summary.json)",
            out.join(harness::depth_gaps::FILE).display()
        ));
    }
    lines
}

/// Merges the shards.
pub fn run(args: Args) -> anyhow::Result<()> {
    let frames = YcbRoot::discover(args.ycb_root.as_deref())?.model_frames().ok();
    // each input checked: a per-frame CSV, not given twice, not empty, whole rows, plausible values, no key in two
    let inputs = harness::records::read_inputs(&args.inputs)?;
    let rows: Vec<FrameRecord> = inputs.into_iter().flat_map(|(_, r)| r).collect();
    let merged = harness::records::merge_records(rows)?;
    // The builds that tracked the inputs (their folders' code.json), each once, in input order; and the RGB-D
    // frames they tracked without depth.
    let mut builds = Vec::new();
    let mut depth = harness::depth_gaps::Counts::new();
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
        for (k, n) in harness::depth_gaps::read(&dir)? {
            *depth.entry(k).or_default() += n;
        }
    }
    // The protocol the inputs were scored under (their config.json), which they must share.
    let protocol = harness::run_protocol::common_protocol(&args.inputs)?;
    // The data they were tracked on (their data.json), which they must share too.
    let data = harness::run_data::common_data(&args.inputs)?;
    if args.out.exists() && !args.out.is_dir() {
        bail!("--out {}: is a file, not a folder", args.out.display());
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let _lock = harness::run_lock::RunLock::acquire(&args.out, "pixtrack merge")?;
    let out_csv = args.out.join("frames.csv");
    if out_csv.exists() {
        bail!("{}: exists; merge into a new folder", out_csv.display());
    }
    let mut w = harness::records::RecordWriter::append(&out_csv)?;
    for r in &merged {
        w.write(r)?;
    }
    harness::depth_gaps::write(&args.out, &depth)?;
    let summaries = write_run_outputs(&args.out, &merged, frames.as_ref(), &depth)?;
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
    for l in warnings(&merged, &depth, &args.out) {
        eprintln!("{l}");
    }
    print!("{}", harness::table::detail_table_md(&summaries));
    Ok(())
}

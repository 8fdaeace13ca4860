//! `pixtrack nightly`: compares a run's summaries with `results/baseline.json`, writes the dated report and the
//! history CSV, and fails (exit 1) on a regression.

use anyhow::{bail, Context};
use datasets::root::YcbRoot;
use harness::regression::{compare, report_md, Baseline, Data, Tracked};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `pixtrack nightly`.
#[derive(clap::Args)]
pub struct Args {
    /// Per-frame CSVs of tonight's runs.
    #[arg(required = true)]
    pub csv: Vec<PathBuf>,
    /// The committed baseline.
    #[arg(long, default_value = "results/baseline.json")]
    pub baseline: PathBuf,
    /// Where the dated report (YYYY-MM-DD.md) and history.csv go.
    #[arg(long, default_value = "results/nightly")]
    pub report_dir: PathBuf,
    /// Write tonight's numbers as the new baseline instead of comparing (after a deliberate change).
    #[arg(long)]
    pub update_baseline: bool,
    /// YCB root (diameters). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
    /// Do not draw the report's PNGs (they need a TrueType font; see README).
    #[arg(long)]
    pub no_plots: bool,
}

/// Today's UTC date as YYYY-MM-DD (civil-from-days, proleptic Gregorian).
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let z = (secs / 86400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{y:04}-{m:02}-{d:02}")
}

/// The history CSV's header: `code` names the builds that tracked the night's runs (`abc1234`, `abc1234+modified`,
/// `unknown`; several joined by `;`).
const HISTORY_HEADER: &str = "date,track,metric,value,baseline,regressed,code";

/// A history written before it had the `code` column gets it, empty on the old rows (nothing else changes).
fn upgrade_history(path: &std::path::Path) -> anyhow::Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let mut lines = text.lines();
    match lines.next() {
        Some("date,track,metric,value,baseline,regressed") => {
            let mut out = format!("{HISTORY_HEADER}\n");
            for l in lines.filter(|l| !l.is_empty()) {
                out.push_str(l);
                out.push_str(",\n");
            }
            std::fs::write(path, out).with_context(|| format!("{}", path.display()))?;
            Ok(())
        }
        Some(HISTORY_HEADER) | None => Ok(()),
        Some(other) => bail!(
            "{}: unknown history header `{other}` (expected `{HISTORY_HEADER}`)",
            path.display()
        ),
    }
}

/// Tonight's summaries with the data they were tracked on: the twin runs' objects pooled over their videos, the
/// real runs' one per clip.
fn tracked_summaries(csvs: &[PathBuf], frames: &datasets::models::ModelFrames) -> anyhow::Result<Vec<Tracked>> {
    let (mut real, mut twin) = (Vec::new(), Vec::new());
    for c in csvs {
        let dir = harness::provenance::run_dir_of(c);
        let rows = harness::records::read_records(c)?;
        match harness::run_data::read_data(&dir)? {
            Some(d) if d.kind == harness::run_data::DataKind::Real => real.extend(rows),
            _ => twin.extend(rows),
        }
    }
    let diam = |o: &str| frames.get(o).ok().map(|x| x.bop_diameter_mm);
    let tag = |data: Data| move |summary| Tracked { data, summary };
    let mut out: Vec<Tracked> = harness::summary::summarize(&twin, &diam)
        .into_iter()
        .map(tag(Data::Twin))
        .collect();
    out.extend(
        harness::summary::summarize_clips(&real, &diam)
            .into_iter()
            .map(tag(Data::Real)),
    );
    Ok(out)
}

/// Runs the comparison.
pub fn run(args: Args) -> anyhow::Result<()> {
    let frames = YcbRoot::discover(args.ycb_root.as_deref())?.model_frames()?;
    let (records, summaries) = harness::summary::summarize_csvs(&args.csv, &frames)?;
    let tracked = tracked_summaries(&args.csv, &frames)?;
    let date = today();
    let code_line = harness::provenance::runs_line(&args.csv)?;
    let code = harness::provenance::runs_short(&args.csv)?;
    if args.update_baseline {
        let b = Baseline::from_summaries(
            &tracked,
            &format!("made by `pixtrack nightly --update-baseline` on {date} from runs tracked by code {code}"),
        );
        std::fs::write(&args.baseline, serde_json::to_string_pretty(&b)?)
            .with_context(|| format!("{}", args.baseline.display()))?;
        println!(
            "baseline written: {} ({} tracks)",
            args.baseline.display(),
            b.entries.len()
        );
        return Ok(());
    }
    let text = std::fs::read_to_string(&args.baseline)
        .with_context(|| format!("{} (make one with --update-baseline)", args.baseline.display()))?;
    let base: Baseline = serde_json::from_str(&text).with_context(|| format!("{}", args.baseline.display()))?;
    let deltas = compare(&tracked, &base);
    std::fs::create_dir_all(&args.report_dir)?;
    let head = format!(
        "{}\n\n{}\n\n{code_line}\n\n{}",
        harness::run_data::data_line(&args.csv)?,
        harness::run_protocol::protocol_line(&args.csv)?,
        harness::preamble::rows_line(&records)
    );
    let mut report = report_md(&date, &deltas, &head);
    if !args.no_plots {
        // Tonight's pictures beside the report: per-frame ADD of each track and the accuracy curves.
        let pic_dir = args.report_dir.join(&date);
        harness::plots::error_trace_png(
            &records,
            &pic_dir.join("add_per_frame.png"),
            &format!("nightly {date}: ADD per frame"),
            50.0,
        )?;
        harness::plots::accuracy_curves(&records, &pic_dir)?;
        report.push_str(&format!(
            "\n## Plots\n\n- [ADD per frame (clipped at 50 mm)]({date}/add_per_frame.png)\n{}",
            harness::plots::curve_files_md(&date, &summaries)
        ));
    }
    let report_path = args.report_dir.join(format!("{date}.md"));
    std::fs::write(&report_path, &report)?;
    let hist = args.report_dir.join("history.csv");
    upgrade_history(&hist)?;
    let fresh = !hist.exists();
    let mut h = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&hist)
        .with_context(|| format!("{}", hist.display()))?;
    if fresh {
        writeln!(h, "{HISTORY_HEADER}")?;
    }
    for d in &deltas {
        let b = d.baseline.map(|b| b.to_string()).unwrap_or_default();
        writeln!(
            h,
            "{date},{},{},{},{b},{},{code}",
            d.key, d.metric, d.today, d.regressed
        )?;
    }
    print!("{report}");
    let n = deltas.iter().filter(|d| d.regressed).count();
    if n > 0 {
        bail!("{n} metrics regressed (report: {})", report_path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_old_history_gets_the_code_column_and_a_new_one_is_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("history.csv");
        upgrade_history(&p).unwrap();
        assert!(!p.exists(), "no file, nothing written");
        std::fs::write(
            &p,
            "date,track,metric,value,baseline,regressed\n2026-12-14,t,add_15,1,1,false\n",
        )
        .unwrap();
        upgrade_history(&p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text, format!("{HISTORY_HEADER}\n2026-12-14,t,add_15,1,1,false,\n"));
        upgrade_history(&p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), text, "upgraded once");
        std::fs::write(&p, "when,what\n").unwrap();
        let e = upgrade_history(&p).unwrap_err().to_string();
        assert!(e.contains("history.csv") && e.contains("when,what"), "{e}");
    }
}

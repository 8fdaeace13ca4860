//! `pixtrack table`: merges the per-frame CSVs of runs (or of the shards of one run) and writes the tables. The
//! inputs are checked first ([`harness::records::read_inputs`]): the same file twice, an empty or foreign file, a
//! torn or implausible row, or a key found twice is a one-line error naming the file and line.

use anyhow::Context;
use datasets::root::YcbRoot;
use std::path::PathBuf;

/// Arguments of `pixtrack table`.
#[derive(clap::Args)]
pub struct Args {
    /// Per-frame CSVs (frames.csv of each run or shard, .csv or .csv.gz); rows of all of them are merged. Each
    /// file once: a file given twice, or a row whose (method, mode, video, object, frame) is in two files, is
    /// refused.
    #[arg(required = true)]
    pub csv: Vec<PathBuf>,
    /// Output folder: paper_table.{md,csv,tex} and details.md are written there.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Method whose rows fill the paper-layout table.
    #[arg(long, default_value = "pixtrack")]
    pub method: String,
    /// Objects (rows of the paper-layout table), comma-separated; default: the paper's five.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "003_cracker_box,004_sugar_box,006_mustard_bottle,021_bleach_cleanser,035_power_drill"
    )]
    pub objects: Vec<String>,
    /// Instead of the paper tables, write one comparison of every method (and ablation) in the CSVs to this
    /// Markdown file.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Instead of the paper tables, write the baselines comparison (every method per mode and object, with the
    /// ratio of --method's fps to each method's) to this Markdown file (`make baselines`).
    #[arg(long)]
    pub baselines: Option<PathBuf>,
    /// Instead of the paper tables, write the per-clip report (`results/real.md`) to this Markdown file: one section
    /// per protocol of the inputs' run folders, each with an overview per method and mode and one row per clip,
    /// object, method and mode; the same numbers as CSV beside it (`.csv`).
    #[arg(long)]
    pub clips: Option<PathBuf>,
    /// Title of the --clips report (the data and protocol are appended).
    #[arg(long, default_value = "Per-clip tracking results")]
    pub title: String,
    /// Preamble paragraphs of the --baselines, --compare or --clips file (what was run, with which binary, on which
    /// machine).
    #[arg(long)]
    pub note: Vec<String>,
    /// YCB root (diameters from models/model_frames.json). Default: $YCB_ROOT, else ../shared/ycb.
    #[arg(long)]
    pub ycb_root: Option<PathBuf>,
    /// Numbers to print beside ours in the paper-layout table (e.g. the paper's Table 1): a CSV with the header
    /// `object,mode,add15,add20,adds15,adds20`, fractions 0–1, empty = unknown.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Row label of the --reference numbers.
    #[arg(long, default_value = "paper")]
    pub reference_label: String,
    /// Do not draw the accuracy–threshold PNGs (they need a TrueType font; see README).
    #[arg(long)]
    pub no_plots: bool,
}

/// Writes the tables.
pub fn run(args: Args) -> anyhow::Result<()> {
    // every input checked before any table is written: a per-frame CSV, not given twice, not empty, whole rows,
    // plausible values, no key in two of them
    harness::records::read_inputs(&args.csv)?;
    let frames = YcbRoot::discover(args.ycb_root.as_deref())?.model_frames()?;
    if let Some(path) = &args.clips {
        let diam = |o: &str| frames.get(o).ok().map(|x| x.bop_diameter_mm);
        let r = harness::clips_report::clips_report(&args.csv, &diam, &args.title, &args.note)?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        std::fs::write(path, &r.markdown).with_context(|| format!("{}", path.display()))?;
        let csv = path.with_extension("csv");
        std::fs::write(&csv, &r.csv).with_context(|| format!("{}", csv.display()))?;
        print!("{}", r.markdown);
        return Ok(());
    }
    let (records, s) = harness::summary::summarize_csvs(&args.csv, &frames)?;
    let head = harness::preamble::preamble(&args.csv, &records)?;
    let context = harness::preamble::title_suffix(&args.csv)?;
    if let Some(path) = &args.baselines {
        let order = ["pixtrack", "keyframes", "icp", "pnp", "hold"];
        let md = format!(
            "# Baselines on the same frames — {context}\n\n{head}\n\n{}\n\nSame frames, same protocol; ADD columns: \
             fraction of frames below 15 % / 20 % of the diameter; fps measured in the same run on the same machine; \
             last column: {} fps ÷ the row's fps (above 1: {} is faster).\n\n{}",
            args.note.join("\n\n"),
            args.method,
            args.method,
            harness::baselines_table::baselines_md(&s, &args.method, &order)
        );
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        std::fs::write(path, &md).with_context(|| format!("{}", path.display()))?;
        print!("{md}");
        return Ok(());
    }
    if let Some(path) = &args.compare {
        // Curves next to the Markdown file, in a folder named after it (ablations.md -> ablations_curves/).
        let stem = path.file_stem().and_then(|x| x.to_str()).unwrap_or("compare");
        let curves_rel = format!("{stem}_curves");
        let curves_dir = path.parent().unwrap_or(std::path::Path::new(".")).join(&curves_rel);
        let curves = if args.no_plots {
            String::new()
        } else {
            harness::plots::accuracy_curves(&records, &curves_dir)?;
            format!(
                "\n## Accuracy–threshold curves\n\n{}",
                harness::plots::curve_files_md(&curves_rel, &s)
            )
        };
        let notes: String = args.note.iter().map(|n| format!("{n}\n\n")).collect();
        let md = format!(
            "# Method and ablation comparison — {context}\n\n{head}\n\n{notes}Same frames, same run protocol. ADD \
             columns: fraction of frames below 15 % / 20 % of the diameter.\n\n{}\n{}{curves}",
            harness::table::compare_table_md(&s),
            harness::table::detail_table_md(&s)
        );
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        std::fs::write(path, &md).with_context(|| format!("{}", path.display()))?;
        print!("{md}");
        return Ok(());
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let reference = args
        .reference
        .as_deref()
        .map(|p| harness::table::Reference::read(p, &args.reference_label))
        .transpose()?;
    let curves = if args.no_plots {
        String::new()
    } else {
        harness::plots::accuracy_curves(&records, &args.out.join("curves"))?;
        format!(
            "\n## Accuracy–threshold curves\n\nFraction of all frames with ADD (ADD-S) below a threshold, 0–100 mm \
             (the curve whose area is the AUC column):\n\n{}",
            harness::plots::curve_files_md("curves", &s)
        )
    };
    let md = format!(
        "# Table 1 layout — {}, {context}\n\n{head}\n\nFraction of frames with ADD / ADD-S below 15 % and 20 % of \
         the object diameter (every frame counts; failed frames are failures).\n\n{}\n## Details\n\n{}{curves}",
        args.method,
        harness::table::paper_table_md(&s, &args.method, &args.objects, reference.as_ref()),
        harness::table::detail_table_md(&s)
    );
    std::fs::write(args.out.join("paper_table.md"), &md)?;
    std::fs::write(args.out.join("paper_table.csv"), harness::table::summaries_csv(&s))?;
    std::fs::write(
        args.out.join("paper_table.tex"),
        harness::table::paper_table_tex(&s, &args.method, &args.objects),
    )?;
    print!("{md}");
    Ok(())
}

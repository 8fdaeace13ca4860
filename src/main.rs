//! The `pixtrack` command line: parses arguments, resolves configuration, calls the libraries, and maps errors to
//! exit codes (0 ok, 1 runtime error, 2 usage error — clap's own). Each subcommand lives in `src/cmd/<name>.rs`.

mod cmd;

use clap::{Parser, Subcommand};

/// PixTrack-rs: NeRF-template 6-DoF object pose tracking and its YCB-Video evaluation harness.
#[derive(Parser)]
#[command(name = "pixtrack", version = harness::provenance::VERSION_LINE, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a JSON summary of one dataset frame (YCB-Video native or BOP): size, K, objects, poses, depth stats.
    Inspect(cmd::inspect::Args),
    /// The main job on an embedded default object, with no external data.
    Demo(cmd::demo::Args),
    /// Object NeRFs: train (hash grid, baked grid, surface points), evaluate on held-out views, benchmark.
    Nerf(cmd::nerf::Args),
    /// Track objects through YCB-Video-format videos and score every frame (per-frame CSV, BOP CSV, summary).
    Eval(cmd::eval::Args),
    /// Merge per-frame CSVs (runs or shards) into the paper-layout tables and accuracy curves.
    Table(cmd::table::Args),
    /// Combine the outputs of sharded `eval` jobs into one run folder (frames.csv, summary.json, BOP CSV).
    Merge(cmd::merge::Args),
    /// Draw the model's contour at the GT (and a run's estimate) on a frame, as a PNG.
    Overlay(cmd::overlay::Args),
    /// Compare tonight's runs with results/baseline.json: dated report, history CSV, exit 1 on a regression.
    Nightly(cmd::nightly::Args),
    /// Compute every metric column of a per-frame CSV again from its poses (new columns, or another camera source).
    Rescore(cmd::rescore::Args),
    /// Refine one object's pose in one frame from a given or perturbed start; prints the pose and diagnostics.
    Refine(cmd::refine::Args),
    /// Basin of convergence: seeded perturbations of the GT on real and rendered frames -> results/basin.md.
    Basin(cmd::basin::Args),
    /// Tracking speed per object on fixed twin clips, RGB and RGB-D, cache on and off, per-stage split.
    BenchTrack(cmd::bench::Args),
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    // The command runs on a worker of rayon's pool, not on the main thread: the tracker's parallel sections
    // (the LM's point chunks, the reference/query feature join) are then forked and joined inside the pool. Called
    // from outside it, each would hand its work to the pool and sleep until done, a thread wake-up per call, which
    // the LM's ~100 calls a frame paid in full (measured: results/README.md, the bench section). The pool's size is
    // rayon's default: RAYON_NUM_THREADS, else one thread per core.
    let result = match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(|| run(cli.command)),
        Err(err) => Err(anyhow::anyhow!("cannot start the thread pool: {err}")),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}

/// Runs one subcommand.
fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Inspect(args) => cmd::inspect::run(args),
        Command::Demo(args) => cmd::demo::run(args),
        Command::Nerf(args) => cmd::nerf::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Table(args) => cmd::table::run(args),
        Command::Merge(args) => cmd::merge::run(args),
        Command::Overlay(args) => cmd::overlay::run(args),
        Command::Nightly(args) => cmd::nightly::run(args),
        Command::Refine(args) => cmd::refine::run(args),
        Command::Rescore(args) => cmd::rescore::run(args),
        Command::Basin(args) => cmd::basin::run(args),
        Command::BenchTrack(args) => cmd::bench::run(args),
    }
}

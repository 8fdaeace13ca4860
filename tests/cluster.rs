//! The sharded evaluation on a real Slurm cluster (`cluster/test.sh`, also `make cluster-test`): a single-node
//! cluster under a temporary folder runs the evaluation as a job array, the merged shards must equal an unsharded
//! run, also after one array task is cancelled mid-track and the array resubmitted. It installs Debian's slurm-wlm
//! and munge when they are missing; where they cannot be installed (not root, no package source) it skips, saying
//! so — with `CI=true` (CI runs as root) that, or missing data, fails instead.

use std::path::Path;

#[test]
fn sharded_eval_on_a_slurm_job_array_equals_an_unsharded_run_also_after_a_cancelled_task() {
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let ycb = std::env::var_os("YCB_ROOT")
        .filter(|v| !v.is_empty())
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ycb"));
    if !ycb.join("data/0001/000001-meta.mat").is_file() {
        assert!(
            !ci,
            "no real frames at {} (set YCB_ROOT); CI=true: fail, not skip",
            ycb.display()
        );
        eprintln!("SKIP: no real frames at {} (set YCB_ROOT)", ycb.display());
        return;
    }
    let out = std::process::Command::new(Path::new(env!("CARGO_MANIFEST_DIR")).join("cluster/test.sh"))
        .arg(env!("CARGO_BIN_EXE_pixtrack"))
        .env("YCB_ROOT", &ycb)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    if out.status.code() == Some(3) {
        assert!(!ci, "CI=true: Slurm could not be installed: {err}");
        eprintln!("SKIP: slurm-wlm and munge are missing and cannot be installed here (see above)");
        return;
    }
    assert!(out.status.success(), "cluster/test.sh failed: {err}");
    assert_eq!(err.matches("same rows: 48 rows").count(), 2, "{err}");
    assert!(err.contains("cluster-test: PASS"), "{err}");
}

//! Which code made a result: the build's version, its git commit and whether its code differed from that commit
//! (recorded at build time by `harness/build.rs`). Every tracking run writes it into its folder (`code.json`),
//! and the tables, reports and `--reuse` read it from there, so a number can be traced to the code behind it.
//!
//! A run folder lists every build that tracked frames into it, in order: a run continued (`--resume`) by a
//! different binary lists both.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `pixtrack --version`: the version, the commit and whether the code differed from it, as `build.rs` saw them.
pub const VERSION_LINE: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("PIXTRACK_COMMIT"),
    ", code modified: ",
    env!("PIXTRACK_MODIFIED"),
    ")"
);

/// The file in a run folder that lists the builds which tracked it.
pub const CODE_FILE: &str = "code.json";

/// One build of the code.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Code {
    /// The workspace version (`Cargo.toml`).
    pub version: String,
    /// The git commit of the checkout the binary was built from; `None` when unknown.
    pub commit: Option<String>,
    /// Whether the code (the crates, the Python workers, the manifests, the lock file) differed from `commit`
    /// when it was built; `None` when unknown.
    pub modified: Option<bool>,
}

impl Code {
    /// This binary.
    pub fn this_build() -> Code {
        let commit = env!("PIXTRACK_COMMIT");
        Code {
            version: env!("CARGO_PKG_VERSION").to_string(),
            commit: (commit != "unknown").then(|| commit.to_string()),
            modified: match env!("PIXTRACK_MODIFIED") {
                "true" => Some(true),
                "false" => Some(false),
                _ => None,
            },
        }
    }

    /// A build nobody recorded (frames tracked before `code.json` existed).
    pub fn unrecorded() -> Code {
        Code {
            version: "unknown".into(),
            commit: None,
            modified: None,
        }
    }

    /// Short form for tables and logs: `abc1234`, `abc1234+modified`, or `unknown`.
    pub fn short(&self) -> String {
        match &self.commit {
            None => "unknown".into(),
            Some(c) => {
                let c = &c[..c.len().min(7)];
                match self.modified {
                    Some(false) => c.to_string(),
                    Some(true) => format!("{c}+modified"),
                    None => format!("{c}+?"),
                }
            }
        }
    }

    /// Whether `self` and `other` are known to be the same code: the same commit, neither modified.
    pub fn same_code(&self, other: &Code) -> bool {
        self.commit.is_some()
            && self.commit == other.commit
            && self.modified == Some(false)
            && other.modified == Some(false)
    }
}

/// What a run folder's `code.json` holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunCode {
    /// The builds that tracked frames into the folder, oldest first (consecutive repeats merged).
    pub builds: Vec<Code>,
}

/// Reads `dir/code.json`: `Ok(None)` when the folder has none (runs made before it was recorded), an error
/// naming the file when it is unreadable or malformed.
pub fn read_run(dir: &Path) -> crate::Result<Option<RunCode>> {
    let path = dir.join(CODE_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| io_error(&path, e))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| crate::HarnessError::Config(format!("{}: not a code record ({e})", path.display())))
}

/// Records `build` as having tracked into `dir`: the only build when `fresh` (the run starts from its first
/// frame), else appended unless it is the last one listed. A folder continued without a record (its frames were
/// tracked before builds were recorded) lists an unknown build first.
pub fn record_run(dir: &Path, build: &Code, fresh: bool) -> crate::Result<RunCode> {
    let mut rc = if fresh {
        RunCode { builds: Vec::new() }
    } else {
        read_run(dir)?.unwrap_or(RunCode {
            builds: vec![Code::unrecorded()],
        })
    };
    if rc.builds.last() != Some(build) {
        rc.builds.push(build.clone());
    }
    write_run(dir, &rc)?;
    Ok(rc)
}

/// Writes `dir/code.json`.
pub fn write_run(dir: &Path, rc: &RunCode) -> crate::Result<()> {
    let path = dir.join(CODE_FILE);
    let text = serde_json::to_string_pretty(rc).expect("RunCode serialises");
    std::fs::write(&path, text).map_err(|e| io_error(&path, e))
}

fn io_error(path: &Path, e: std::io::Error) -> crate::HarnessError {
    crate::HarnessError::Config(format!("{}: {e}", path.display()))
}

/// The run folder of a per-frame CSV: its parent (a run folder holds `frames.csv` and `code.json`).
fn run_dir(csv: &Path) -> PathBuf {
    csv.parent().map(Path::to_path_buf).unwrap_or_default()
}

/// The per-frame CSV named by `input`: a run folder's `frames.csv`, or the file itself.
pub fn frames_csv_of(input: &Path) -> PathBuf {
    if input.is_dir() {
        input.join("frames.csv")
    } else {
        input.to_path_buf()
    }
}

/// The run folder named by `input`: the folder itself, or the folder of a per-frame CSV.
pub fn run_dir_of(input: &Path) -> PathBuf {
    if input.is_dir() {
        input.to_path_buf()
    } else {
        run_dir(input)
    }
}

/// The builds `dir`'s record lists; `None` when it has no record or an empty one.
fn recorded_builds(dir: &Path) -> crate::Result<Option<Vec<Code>>> {
    Ok(read_run(dir)?.map(|rc| rc.builds).filter(|b| !b.is_empty()))
}

/// One line naming the code behind the runs whose per-frame CSVs are `csvs`, for the preamble of a table or
/// report: each build with the number of runs it tracked, and how many runs record none.
pub fn runs_line(csvs: &[PathBuf]) -> crate::Result<String> {
    let mut by_build: BTreeMap<String, usize> = BTreeMap::new();
    let mut unrecorded = 0;
    let mut dirs: Vec<PathBuf> = csvs.iter().map(|c| run_dir(c)).collect();
    dirs.sort();
    dirs.dedup();
    for d in &dirs {
        match recorded_builds(d)? {
            Some(builds) => {
                let label = builds.iter().map(Code::short).collect::<Vec<_>>().join(" then ");
                *by_build.entry(label).or_default() += 1;
            }
            None => unrecorded += 1,
        }
    }
    let runs = |n: usize| format!("{n} run{}", if n == 1 { "" } else { "s" });
    let tracked: Vec<String> = by_build.iter().map(|(b, n)| format!("{b} ({})", runs(*n))).collect();
    let mut parts = Vec::new();
    if !tracked.is_empty() {
        parts.push(format!("runs tracked by {}", tracked.join(", ")));
    }
    if unrecorded > 0 {
        parts.push(format!("the code of {} not recorded", runs(unrecorded)));
    }
    Ok(format!(
        "Code: {}; tabulated by {}.",
        parts.join("; "),
        Code::this_build().short()
    ))
}

/// The builds named in the run folders of `csvs`, each once, as short labels in first-seen order (`unknown`
/// for a folder without a record): the nightly history's `code` column.
pub fn runs_short(csvs: &[PathBuf]) -> crate::Result<String> {
    let mut seen: Vec<String> = Vec::new();
    for c in csvs {
        let labels: Vec<String> = match recorded_builds(&run_dir(c))? {
            Some(builds) => builds.iter().map(Code::short).collect(),
            None => vec!["unknown".into()],
        };
        for l in labels {
            if !seen.contains(&l) {
                seen.push(l);
            }
        }
    }
    Ok(seen.join(";"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(commit: Option<&str>, modified: Option<bool>) -> Code {
        Code {
            version: "0.1.0".into(),
            commit: commit.map(String::from),
            modified,
        }
    }

    #[test]
    fn short_labels_and_same_code() {
        let c = "0123456789abcdef0123456789abcdef01234567";
        assert_eq!(build(Some(c), Some(false)).short(), "0123456");
        assert_eq!(build(Some(c), Some(true)).short(), "0123456+modified");
        assert_eq!(build(None, None).short(), "unknown");
        assert!(build(Some(c), Some(false)).same_code(&build(Some(c), Some(false))));
        assert!(
            !build(Some(c), Some(true)).same_code(&build(Some(c), Some(true))),
            "modified: not known equal"
        );
        assert!(!build(None, None).same_code(&build(None, None)));
        let other = "f123456789abcdef0123456789abcdef01234567";
        assert!(!build(Some(c), Some(false)).same_code(&build(Some(other), Some(false))));
    }

    #[test]
    fn this_build_matches_the_version_line() {
        let b = Code::this_build();
        assert!(VERSION_LINE.starts_with(&b.version));
        match &b.commit {
            Some(c) => {
                assert_eq!(c.len(), 40, "a full commit hash: {c}");
                assert!(VERSION_LINE.contains(c.as_str()));
            }
            None => assert!(VERSION_LINE.contains("commit unknown")),
        }
    }

    #[test]
    fn a_run_folder_lists_the_builds_that_tracked_it() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(read_run(dir.path()).unwrap(), None);
        let a = build(Some("a".repeat(40).as_str()), Some(false));
        let b = build(Some("b".repeat(40).as_str()), Some(true));
        record_run(dir.path(), &a, true).unwrap();
        record_run(dir.path(), &a, false).unwrap();
        let rc = record_run(dir.path(), &b, false).unwrap();
        assert_eq!(
            rc.builds,
            vec![a.clone(), b.clone()],
            "continued by another build: both listed once"
        );
        assert_eq!(read_run(dir.path()).unwrap(), Some(rc));
        let old = tempfile::tempdir().unwrap();
        let continued = record_run(old.path(), &a, false).unwrap();
        assert_eq!(
            continued.builds,
            vec![Code::unrecorded(), a.clone()],
            "frames from before the record"
        );
        assert_eq!(
            record_run(dir.path(), &a, true).unwrap().builds,
            vec![a.clone()],
            "fresh: only this one"
        );

        let other = tempfile::tempdir().unwrap();
        let csvs = vec![dir.path().join("frames.csv"), other.path().join("frames.csv")];
        let line = runs_line(&csvs).unwrap();
        assert!(line.contains("aaaaaaa (1 run)"), "{line}");
        assert!(line.contains("the code of 1 run not recorded"), "{line}");
        assert_eq!(runs_short(&csvs).unwrap(), "aaaaaaa;unknown");

        std::fs::write(dir.path().join(CODE_FILE), "{\"builds\": 3}").unwrap();
        let e = read_run(dir.path()).unwrap_err().to_string();
        assert!(e.contains("code.json"), "{e}");
    }
}

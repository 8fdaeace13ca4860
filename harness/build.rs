//! Records which code a build is: the git commit of the checkout it was built from and whether the code in it
//! differs from that commit (`harness::provenance` reads both). Outside a git checkout (a source archive, a copy
//! without `.git`) or without `git`, both are "unknown".

use std::path::{Path, PathBuf};
use std::process::Command;

/// What decides the results: the workspace's crates, the harness's Python workers, the manifests and the lock file.
const CODE: &[&str] = &[
    "src",
    "geometry",
    "datasets",
    "tracker",
    "harness",
    "Cargo.toml",
    "Cargo.lock",
];

fn git(root: &Path, args: &[&str]) -> Option<String> {
    // --no-optional-locks: never refresh the index, so a build does not touch what it watches
    let out = Command::new("git")
        .arg("--no-optional-locks")
        .arg("-C")
        .arg(root)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR")).join("..");
    let commit = git(&root, &["rev-parse", "HEAD"]).filter(|c| c.len() == 40);
    let mut status_args = vec!["status", "--porcelain", "--"];
    status_args.extend(CODE);
    let modified = commit
        .as_ref()
        .and_then(|_| git(&root, &status_args))
        .map(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=PIXTRACK_COMMIT={}",
        commit.as_deref().unwrap_or("unknown")
    );
    println!(
        "cargo:rustc-env=PIXTRACK_MODIFIED={}",
        modified.map_or("unknown", |m| if m { "true" } else { "false" })
    );
    // Run again when the commit moves or the code changes (cargo scans directories recursively): HEAD in the
    // checkout's git folder, the branch's ref and packed-refs in the common one (a `git worktree` keeps its refs
    // there, not beside its HEAD).
    if let Some(dir) = git(&root, &["rev-parse", "--absolute-git-dir"]) {
        let dir = PathBuf::from(dir);
        let common = git(&root, &["rev-parse", "--git-common-dir"])
            .map(|c| root.join(c))
            .unwrap_or_else(|| dir.clone());
        let mut watch = vec![dir.join("HEAD"), common.join("packed-refs")];
        if let Some(branch) = git(&root, &["symbolic-ref", "-q", "HEAD"]) {
            let loose = common.join(&branch);
            // a packed ref has no file until the next commit writes one: watch its folder then
            watch.push(match loose.parent() {
                Some(parent) if !loose.exists() => parent.to_path_buf(),
                _ => loose,
            });
        }
        // only paths that exist: a missing one makes cargo run this script on every build
        for p in watch.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    // The Python workers' folder gets __pycache__ when they run: watch their sources, not the folder.
    for c in CODE.iter().filter(|c| **c != "harness") {
        println!("cargo:rerun-if-changed={}", root.join(c).display());
    }
    for p in ["harness/src", "harness/build.rs", "harness/Cargo.toml"] {
        println!("cargo:rerun-if-changed={}", root.join(p).display());
    }
    if let Ok(dir) = std::fs::read_dir(root.join("harness/py/pixtrack_baselines")) {
        for e in dir.flatten() {
            if e.path().extension().is_some_and(|x| x == "py") {
                println!("cargo:rerun-if-changed={}", e.path().display());
            }
        }
    }
}

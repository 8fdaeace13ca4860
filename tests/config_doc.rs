//! `docs/configuration.md` is what `tools/config_doc.py` makes from this binary's default configuration and the
//! sources' doc comments: a changed default or field doc without `make config-doc` fails here.

use std::process::Command;

#[test]
fn the_configuration_doc_is_up_to_date() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("python3")
        .arg(repo.join("tools/config_doc.py"))
        .args(["--check", "--pixtrack", env!("CARGO_BIN_EXE_pixtrack")])
        .current_dir(repo)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn print_method_gives_the_default_configuration_with_the_frame_motion_prior() {
    let out = Command::new(env!("CARGO_BIN_EXE_pixtrack"))
        .args(["eval", "--print-method"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["align"]["motion_prior"]["all_levels"], serde_json::Value::Bool(true));
    assert_eq!(v["template"], "nerf");
}

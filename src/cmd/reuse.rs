//! `pixtrack eval --reuse`: what to do with a run folder that already holds frames, decided from the configuration
//! the folder records (`config.json`, `method.json`) against the one this invocation would use.
//!
//! The make targets that skip finished runs (`paper-table`, `baselines`) used to test only that `summary.json`
//! existed, so after a change of a default (say an LM tolerance) they re-tabulated the old poses without a word.
//! A change of the code that leaves every configuration field as it was does not make a run start again: the
//! folder's `code.json` says which build tracked it, and [`code_note`] says so when it is not this one (remove
//! the folder, or choose another `RUNS=`, when such a change alters results).

use serde_json::Value;
use std::path::Path;

/// What `--reuse` does with `--out`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reuse {
    /// A finished run made with this configuration: kept, nothing is tracked again.
    Keep,
    /// A partial run made with this configuration: continued (`--resume`).
    Continue,
    /// Nothing to reuse (no frames yet), or frames made with another configuration (the reason names the first
    /// field that differs): the run starts from its first frame, old frames removed.
    Fresh(Option<String>),
}

/// The first place where `a` and `b` differ, as a dotted path (`""` for the values themselves); `None` if equal.
pub fn first_difference(a: &Value, b: &Value) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(p), Some(q)) => first_difference(p, q).map(|d| join(k, &d)),
                _ => Some(k.clone()),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q).map(|d| join(&i.to_string(), &d))),
        _ => (a != b).then(String::new),
    }
}

fn join(head: &str, rest: &str) -> String {
    if rest.is_empty() {
        head.to_string()
    } else {
        format!("{head}.{rest}")
    }
}

/// Reads `path` as JSON; `None` when it is missing or not JSON.
fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The decision for the run folder `out`, given the run configuration this invocation would write to
/// `config.json` (its `resume` and `out_csv` fields are ignored) and, for methods that record one, the method configuration it
/// would compare with `method.json` (under `method_key` when the file nests it, as icp / pnp do under `baseline`).
pub fn decide(out: &Path, run_config: &Value, method: Option<&Value>, method_key: Option<&str>) -> Reuse {
    let frames = out.join("frames.csv");
    if std::fs::metadata(&frames).map(|m| m.len() == 0).unwrap_or(true) {
        return Reuse::Fresh(None);
    }
    let strip = |v: &Value| {
        let mut v = v.clone();
        if let Value::Object(m) = &mut v {
            // how to write, not what: a moved folder keeps its run
            m.remove("resume");
            m.remove("out_csv");
        }
        v
    };
    let Some(old_run) = read_json(&out.join("config.json")) else {
        return Reuse::Fresh(Some("config.json is missing or not JSON".into()));
    };
    if let Some(d) = first_difference(&strip(&old_run), &strip(run_config)) {
        return Reuse::Fresh(Some(format!("config.json field `{d}` differs")));
    }
    if let Some(new) = method {
        let old = read_json(&out.join("method.json"));
        let old = match method_key {
            Some(k) => old.and_then(|v| v.get(k).cloned()),
            None => old,
        };
        let Some(old) = old else {
            return Reuse::Fresh(Some("method.json is missing or not JSON".into()));
        };
        if let Some(d) = first_difference(&old, new) {
            let field = method_key.map_or(d.clone(), |k| join(k, &d));
            return Reuse::Fresh(Some(format!("method.json field `{field}` differs")));
        }
    }
    if out.join("summary.json").is_file() {
        Reuse::Keep
    } else {
        Reuse::Continue
    }
}

/// For `--reuse-code`: why the folder's frames are not known to be this code's (`None` when they are: every build
/// it lists is this one, a known commit without uncommitted changes).
pub fn other_code(out: &Path) -> anyhow::Result<Option<String>> {
    use harness::provenance::{read_run, Code};
    let this = Code::this_build();
    Ok(match read_run(out)? {
        None => Some(format!("no {} records its code", harness::provenance::CODE_FILE)),
        Some(rc) => rc
            .builds
            .iter()
            .find(|b| !b.same_code(&this))
            .map(|b| format!("tracked by code {}, this binary is {}", b.short(), this.short())),
    })
}

/// What `--reuse` adds to its message about a kept or continued run: nothing when the folder's last build is
/// known to be this code, else which build tracked it and which one this is.
pub fn code_note(out: &Path) -> anyhow::Result<String> {
    use harness::provenance::{read_run, Code};
    let this = Code::this_build();
    let last = read_run(out)?.and_then(|rc| rc.builds.last().cloned());
    Ok(match last {
        Some(b) if b.same_code(&this) => String::new(),
        Some(b) => format!(
            "; tracked by code {}, this binary is {} (remove the folder if the code change alters results)",
            b.short(),
            this.short()
        ),
        None => format!(
            "; the folder does not record which code tracked it (no {}), this binary is {}",
            harness::provenance::CODE_FILE,
            this.short()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_difference_is_named_by_its_path() {
        let a = json!({"align": {"lm": {"tol": 1e-5, "caps": [30, 30]}}, "mode": "rgb"});
        assert_eq!(first_difference(&a, &a), None);
        let b = json!({"align": {"lm": {"tol": 1e-5, "caps": [30, 20]}}, "mode": "rgb"});
        assert_eq!(first_difference(&a, &b).as_deref(), Some("align.lm.caps.1"));
        let c = json!({"align": {"lm": {"tol": 1e-5, "caps": [30, 30], "scale": 30.0}}, "mode": "rgb"});
        assert_eq!(first_difference(&a, &c).as_deref(), Some("align.lm.scale"));
        assert_eq!(first_difference(&json!(1), &json!(2)).as_deref(), Some(""));
    }

    #[test]
    fn a_run_is_kept_continued_or_started_again_by_what_it_records() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        let run = json!({"dataset": "work/twin", "frames": [1, 600], "resume": false, "out_csv": "a/frames.csv"});
        let method = json!({"align": {"lm": {"coarse_step_tol_scale": 30.0}}});
        // Nothing there yet.
        assert_eq!(decide(out, &run, Some(&method), None), Reuse::Fresh(None));
        std::fs::write(out.join("frames.csv"), "method,mode\npixtrack,rgb\n").unwrap();
        std::fs::write(
            out.join("config.json"),
            json!({"dataset": "work/twin", "frames": [1, 600], "resume": true}).to_string(),
        )
        .unwrap();
        std::fs::write(out.join("method.json"), method.to_string()).unwrap();
        // Same configuration (`resume` aside), no summary: a partial run, continued; with the summary: kept.
        assert_eq!(decide(out, &run, Some(&method), None), Reuse::Continue);
        std::fs::write(out.join("summary.json"), "{}").unwrap();
        assert_eq!(decide(out, &run, Some(&method), None), Reuse::Keep);
        // A default that changed since: started again, naming the field.
        let newer = json!({"align": {"lm": {"coarse_step_tol_scale": 1.0}}});
        assert_eq!(
            decide(out, &run, Some(&newer), None),
            Reuse::Fresh(Some(
                "method.json field `align.lm.coarse_step_tol_scale` differs".into()
            ))
        );
        // Other frames.
        let other = json!({"dataset": "work/twin", "frames": [1, 100], "resume": false});
        assert_eq!(
            decide(out, &other, Some(&method), None),
            Reuse::Fresh(Some("config.json field `frames.1` differs".into()))
        );
        // A method file that nests its settings (icp / pnp).
        std::fs::write(
            out.join("method.json"),
            json!({"baseline": {"kind": "icp"}, "worker": {}}).to_string(),
        )
        .unwrap();
        assert_eq!(
            decide(out, &run, Some(&json!({"kind": "icp"})), Some("baseline")),
            Reuse::Keep
        );
        assert_eq!(
            decide(out, &run, Some(&json!({"kind": "pnp"})), Some("baseline")),
            Reuse::Fresh(Some("method.json field `baseline.kind` differs".into()))
        );
        // Methods without a method file (hold) compare the run configuration only.
        assert_eq!(decide(out, &run, None, None), Reuse::Keep);
    }

    #[test]
    fn a_kept_run_says_when_other_code_tracked_it() {
        use harness::provenance::{record_run, Code};
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        assert!(code_note(out).unwrap().contains("does not record"));
        let older = Code {
            version: "0.0.9".into(),
            commit: Some("c".repeat(40)),
            modified: Some(false),
        };
        record_run(out, &older, true).unwrap();
        let note = code_note(out).unwrap();
        assert!(note.contains("tracked by code ccccccc"), "{note}");
        let this = Code::this_build();
        record_run(out, &this, true).unwrap();
        let note = code_note(out).unwrap();
        // Silent only when this build is known to be unmodified code of a known commit.
        assert_eq!(note.is_empty(), this.same_code(&this), "{note}");
    }
}

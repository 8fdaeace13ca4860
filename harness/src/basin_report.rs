//! `results/basin.md`: the basin tables of [`crate::basin`] in Markdown, and every trial as CSV.
//!
//! Real frames: per object × frame × mode × template × perturbation, the rate of ADD < `add_fraction` of the
//! diameter and the median ADD, with the target (≥ `target_rate` at the target perturbation) marked.
//! Rendered (twin) frames: the rate within the mode's translation / rotation tolerances.

use crate::basin::{CaseResult, Perturbation};
use crate::error::Result;
use datasets::DatasetError;
use std::fmt::Write as _;
use std::path::Path;

/// What the report checks.
#[derive(Debug, Clone)]
pub struct Targets {
    /// ADD threshold on real frames, fraction of the diameter.
    pub add_fraction: f64,
    /// Required rate at `target_perturbation` on real frames.
    pub target_rate: f64,
    /// The perturbation the real-frame target applies to.
    pub target_perturbation: Perturbation,
    /// Rendered frames, RGB: translation (mm) and rotation (degrees) tolerances.
    pub twin_rgb: (f64, f64),
    /// Rendered frames, RGB-D.
    pub twin_rgbd: (f64, f64),
    /// Required rate within tolerance on rendered frames.
    pub twin_rate: f64,
}

impl Default for Targets {
    fn default() -> Self {
        Targets {
            add_fraction: 0.05,
            target_rate: 0.8,
            target_perturbation: Perturbation {
                translation_m: 0.02,
                rotation_deg: 5.0,
            },
            twin_rgb: (2.0, 0.2),
            twin_rgbd: (1.0, 0.1),
            twin_rate: 0.95,
        }
    }
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

/// The real-frame table.
pub fn real_table(cases: &[CaseResult], t: &Targets) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| object | frame | mode | template | start | ADD < {:.0} % d | median ADD (mm) | median start ADD (mm) | p90 ADD (mm) | hit cap | trials | s/trial |",
        t.add_fraction * 100.0
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cases {
        let rate = c.add_rate(t.add_fraction);
        let mark = if c.perturbation == t.target_perturbation {
            if rate >= t.target_rate {
                " ✓"
            } else {
                " ✗"
            }
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "| {} | {}/{:06} | {} | {} | {} | {}{} | {:.1} | {:.1} | {:.1} | {} | {} | {:.2} |",
            c.object,
            c.video,
            c.frame,
            c.mode,
            c.template,
            c.perturbation.label(),
            pct(rate),
            mark,
            c.median_add_mm(),
            c.median_of(|x| x.init_add_mm),
            quantile(c.trials.iter().map(|x| x.add_mm), 0.9),
            pct(c.cap_rate()),
            c.trials.len(),
            c.median_of(|x| x.seconds),
        );
    }
    s
}

/// The rendered-frame table.
pub fn twin_table(cases: &[CaseResult], t: &Targets) -> String {
    let mut s = String::new();
    s.push_str("| object | frame | mode | template | start | tolerance | within | median Δt (mm) | median Δr (°) | median along ray (mm) | median about ray (°) | median ADD (mm) | trials |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cases {
        let (tt, tr) = if c.mode == "rgbd" { t.twin_rgbd } else { t.twin_rgb };
        let rate = c.within_rate(tt, tr);
        let mark = if rate >= t.twin_rate { "✓" } else { "✗" };
        let _ = writeln!(
            s,
            "| {} | {}/{} | {} | {} | {} | {tt} mm / {tr}° | {} {mark} | {:.2} | {:.3} | {:+.2} | {:+.3} | {:.2} | {} |",
            c.object,
            c.video,
            match c.frame {
                0 => "all".to_string(),
                f => format!("{f:06}"),
            },
            c.mode,
            c.template,
            c.perturbation.label(),
            pct(rate),
            c.median_of(|x| x.trans_mm),
            c.median_of(|x| x.rot_deg),
            c.median_of(|x| x.along_ray_mm),
            c.median_of(|x| x.rot_about_ray_deg),
            c.median_add_mm(),
            c.trials.len(),
        );
    }
    s
}

/// The rendered-frame check across twin variants: one row per (object, mode, template) of `pooled` (cases pooled
/// over their frames, [`crate::basin::pool_frames`]), one column per source in `sources` (e.g. the twin as rendered,
/// the same frames without shading, without shading and sensor noise), each cell "rate within the mode's tolerance
/// (median Δr °)". Rows follow the first appearance of their key; a source without the case reads "–".
pub fn variant_table(pooled: &[CaseResult], sources: &[String], t: &Targets) -> String {
    let mut s = String::from("| object | mode | template | tolerance |");
    for src in sources {
        let _ = write!(s, " {src} |");
    }
    s.push_str("\n|---|---|---|---|");
    s.push_str(&"---|".repeat(sources.len()));
    s.push('\n');
    let mut keys: Vec<(&str, &str, &str)> = Vec::new();
    for c in pooled {
        let k = (c.object.as_str(), c.mode.as_str(), c.template.as_str());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (object, mode, template) in keys {
        let (tt, tr) = if mode == "rgbd" { t.twin_rgbd } else { t.twin_rgb };
        let _ = write!(s, "| {object} | {mode} | {template} | {tt} mm / {tr}° |");
        for src in sources {
            match pooled.iter().find(|c| {
                (
                    c.source.as_str(),
                    c.object.as_str(),
                    c.mode.as_str(),
                    c.template.as_str(),
                ) == (src, object, mode, template)
            }) {
                Some(c) => {
                    let rate = c.within_rate(tt, tr);
                    let mark = if rate >= t.twin_rate { " ✓" } else { "" };
                    let _ = write!(s, " {}{mark} ({:.3}°) |", pct(rate), c.median_of(|x| x.rot_deg));
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

/// The `q`-quantile (nearest rank) of the values, failed trials (`NaN`) counting as infinitely bad.
pub fn quantile(values: impl IntoIterator<Item = f64>, q: f64) -> f64 {
    let mut v: Vec<f64> = values
        .into_iter()
        .map(|x| if x.is_nan() { f64::INFINITY } else { x })
        .collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// Writes every trial of `cases` as CSV.
pub fn write_trials_csv(path: &Path, cases: &[CaseResult]) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| DatasetError::io(d, e))?;
    }
    let mut s = String::from(
        "source,video,frame,object,mode,template,translation_m,rotation_deg,trial,init_add_mm,add_mm,trans_mm,rot_deg,iterations,hit_cap,termination,seconds,along_ray_mm,rot_about_ray_deg\n",
    );
    for c in cases {
        for t in &c.trials {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.5},{},{},{},{:.4},{:.4},{:.5}",
                c.source,
                c.video,
                c.frame,
                c.object,
                c.mode,
                c.template,
                c.perturbation.translation_m,
                c.perturbation.rotation_deg,
                t.trial,
                t.init_add_mm,
                t.add_mm,
                t.trans_mm,
                t.rot_deg,
                t.iterations,
                t.hit_cap,
                t.termination.replace(',', ";"),
                t.seconds,
                t.along_ray_mm,
                t.rot_about_ray_deg
            );
        }
    }
    std::fs::write(path, s).map_err(|e| DatasetError::io(path, e).into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basin::Trial;

    #[test]
    fn tables_mark_the_targets() {
        let trial = |add_mm: f64| Trial {
            trial: 0,
            init_add_mm: 20.0,
            add_mm,
            trans_mm: add_mm / 2.0,
            rot_deg: 0.01,
            along_ray_mm: 0.0,
            rot_about_ray_deg: 0.0,
            iterations: 3,
            hit_cap: false,
            termination: "Step".into(),
            seconds: 0.1,
        };
        let case = |adds: &[f64], mode: &str| CaseResult {
            source: "real".into(),
            video: "0050".into(),
            frame: 629,
            object: "003_cracker_box".into(),
            mode: mode.into(),
            template: "nerf".into(),
            perturbation: Targets::default().target_perturbation,
            diameter_mm: 100.0,
            trials: adds.iter().map(|&a| trial(a)).collect(),
        };
        let t = Targets::default();
        let real = real_table(&[case(&[1.0, 2.0, 3.0, 4.0, 6.0], "rgb"), case(&[1.0, 6.0], "rgb")], &t);
        assert!(real.contains("| 80 % ✓ |"), "{real}");
        assert!(real.contains("| 50 % ✗ |"), "{real}");
        assert!(real.contains("0050/000629"), "{real}");
        // RGB-D tolerance 1 mm: Δt = 0.5 passes, Δt = 1.5 does not
        let twin = twin_table(&[case(&[1.0, 3.0], "rgbd")], &t);
        assert!(twin.contains("| 50 % ✗ |"), "{twin}");
        // One column per source; a source lacking the case reads "–".
        let mut amb = case(&[1.0, 1.0], "rgbd");
        amb.source = "ambient".into();
        let mut base = case(&[1.0, 3.0], "rgbd");
        base.source = "twin".into();
        let sources = ["twin".to_string(), "ambient".to_string(), "clean".to_string()];
        let v = variant_table(&[base, amb], &sources, &t);
        assert!(
            v.contains("| 003_cracker_box | rgbd | nerf | 1 mm / 0.1° | 50 % (0.010°) | 100 % ✓ (0.010°) | – |"),
            "{v}"
        );
        assert_eq!(v.lines().count(), 3, "{v}");
        assert_eq!(quantile([3.0, 1.0, f64::NAN, 2.0], 0.5), 2.0);
        assert_eq!(quantile([3.0, 1.0, f64::NAN, 2.0], 0.9), f64::INFINITY);
    }
}

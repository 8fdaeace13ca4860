//! `results/baselines.md`: every method of a set of runs side by side, per mode and object — ADD / ADD-S below 15 %
//! and 20 % of the diameter, AUC, relocalisations, jitter, fps — with the ratio of our method's fps to each
//! method's, measured on the same frames in the same run.
//!
//! The fps ratio of a row is `fps(ours, mode, object) / fps(row)`: above 1, ours is faster. The average row of a
//! method is the mean over the objects it ran on for the fractions, AUCs and jitter, the sum for relocalisations,
//! and for fps the total frames over the total step time (`Σ frames / Σ frames/fps`).

use crate::summary::Summary;
use std::collections::BTreeSet;
use std::fmt::Write;

/// The row order of the methods: `order` first (those present), then any other method alphabetically.
fn methods_in_order(summaries: &[Summary], order: &[&str]) -> Vec<String> {
    let present: BTreeSet<&str> = summaries.iter().map(|s| s.method.as_str()).collect();
    let mut out: Vec<String> = order
        .iter()
        .filter(|m| present.contains(*m))
        .map(|m| m.to_string())
        .collect();
    out.extend(present.iter().filter(|m| !order.contains(m)).map(|m| m.to_string()));
    out
}

/// The average of one method over `rows` (one per object), as a summary named "average".
pub fn average(rows: &[&Summary]) -> Option<Summary> {
    let first = rows.first()?;
    let n = rows.len() as f64;
    let mean = |f: &dyn Fn(&Summary) -> f64| rows.iter().map(|s| f(s)).sum::<f64>() / n;
    let seconds: f64 = rows
        .iter()
        .map(|s| if s.fps > 0.0 { s.frames as f64 / s.fps } else { 0.0 })
        .sum();
    let frames: usize = rows.iter().map(|s| s.frames).sum();
    Some(Summary {
        method: first.method.clone(),
        mode: first.mode.clone(),
        object: "average".into(),
        diameter_mm: mean(&|s| s.diameter_mm),
        frames,
        failures: rows.iter().map(|s| s.failures).sum(),
        relocalizations: rows.iter().map(|s| s.relocalizations).sum(),
        add_below: std::array::from_fn(|i| mean(&|s| s.add_below[i])),
        adds_below: std::array::from_fn(|i| mean(&|s| s.adds_below[i])),
        auc_add: mean(&|s| s.auc_add),
        auc_adds: mean(&|s| s.auc_adds),
        jitter_mm: mean(&|s| s.jitter_mm),
        jitter_deg: mean(&|s| s.jitter_deg),
        median_add_mm: mean(&|s| s.median_add_mm),
        median_rot_deg: mean(&|s| s.median_rot_deg),
        tracker_failures: rows.iter().map(|s| s.tracker_failures).sum(),
        median_prj_px: rows.iter().map(|s| s.median_prj_px).sum::<Option<f64>>().map(|t| t / n),
        auc_prj: rows.iter().map(|s| s.auc_prj).sum::<Option<f64>>().map(|t| t / n),
        fps: if seconds > 0.0 { frames as f64 / seconds } else { 0.0 },
        cache_hit_rate: mean(&|s| s.cache_hit_rate),
        ..Default::default()
    })
}

/// fps as a cell: one decimal, or `>10000` for methods that do no work per frame (`hold`).
pub fn fps_cell(fps: f64) -> String {
    if fps > 1e4 {
        ">10000".into()
    } else {
        format!("{fps:.1}")
    }
}

fn ratio(ours: Option<f64>, theirs: f64) -> String {
    match ours {
        Some(o) if theirs > 1e4 && o > 0.0 => "<0.01".into(),
        Some(o) if theirs > 0.0 && o > 0.0 => format!("{:.2}", o / theirs),
        _ => "–".into(),
    }
}

/// The comparison tables, one per mode present (`rgb`, then `rgbd`), rows grouped by object (and an average per
/// method), methods in `order` first; `ours` is the method whose fps the ratios divide.
pub fn baselines_md(summaries: &[Summary], ours: &str, order: &[&str]) -> String {
    let methods = methods_in_order(summaries, order);
    let mut out = String::new();
    for mode in ["rgb", "rgbd"] {
        let in_mode: Vec<&Summary> = summaries.iter().filter(|s| s.mode == mode).collect();
        if in_mode.is_empty() {
            continue;
        }
        let objects: BTreeSet<&str> = in_mode.iter().map(|s| s.object.as_str()).collect();
        let _ = writeln!(out, "## {}\n", if mode == "rgb" { "RGB" } else { "RGB-D" });
        let _ = writeln!(
            out,
            "| object | method | frames | ADD 15% | ADD 20% | ADD-S 15% | ADD-S 20% | AUC ADD | AUC ADD-S | PRJ-AUC | \
             median PRJ (px) | relocalizations | jitter (mm) | jitter (°) | fps | {ours} fps ÷ fps |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        let row = |out: &mut String, s: &Summary, ours_fps: Option<f64>| {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {:.2} | {:.3} | {} | {} |",
                s.object,
                s.method,
                s.frames,
                s.add_below[2],
                s.add_below[3],
                s.adds_below[2],
                s.adds_below[3],
                s.auc_add,
                s.auc_adds,
                crate::table::opt(s.auc_prj, 3),
                crate::table::opt(s.median_prj_px, 2),
                s.relocalizations,
                s.jitter_mm,
                s.jitter_deg,
                fps_cell(s.fps),
                ratio(ours_fps, s.fps)
            );
        };
        for o in &objects {
            let ours_fps = in_mode
                .iter()
                .find(|s| s.object == *o && s.method == ours)
                .map(|s| s.fps);
            for m in &methods {
                if let Some(s) = in_mode.iter().find(|s| s.object == *o && &s.method == m) {
                    row(&mut out, s, ours_fps);
                }
            }
        }
        let avgs: Vec<Summary> = methods
            .iter()
            .filter_map(|m| average(&in_mode.iter().copied().filter(|s| &s.method == m).collect::<Vec<_>>()))
            .collect();
        let ours_avg = avgs.iter().find(|s| s.method == ours).map(|s| s.fps);
        for a in &avgs {
            let mut a = a.clone();
            a.object = "**average**".into();
            row(&mut out, &a, ours_avg);
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(method: &str, mode: &str, object: &str, frames: usize, fps: f64, add15: f64) -> Summary {
        Summary {
            method: method.into(),
            mode: mode.into(),
            object: object.into(),
            diameter_mm: 200.0,
            frames,
            failures: 0,
            relocalizations: 1,
            add_below: [0.0, 0.0, add15, add15],
            adds_below: [0.0, 0.0, add15, add15],
            auc_add: 0.5,
            auc_adds: 0.5,
            jitter_mm: 1.0,
            jitter_deg: 0.1,
            median_add_mm: 2.0,
            fps,
            cache_hit_rate: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn average_fps_is_total_frames_over_total_time_and_ratios_divide_ours() {
        // 100 frames at 10 fps (10 s) + 100 frames at 30 fps (3.33 s): 200 frames in 13.33 s = 15 fps, not the mean 20
        let a = average(&[&s("x", "rgb", "a", 100, 10.0, 1.0), &s("x", "rgb", "b", 100, 30.0, 0.5)]).unwrap();
        assert!((a.fps - 200.0 / (10.0 + 100.0 / 30.0)).abs() < 1e-9, "{}", a.fps);
        assert!((a.add_below[2] - 0.75).abs() < 1e-12);
        assert_eq!(a.relocalizations, 2);

        let rows = vec![
            s("hold", "rgb", "a", 10, 1e7, 0.1),
            s("pixtrack", "rgb", "a", 10, 12.0, 1.0),
            s("pnp", "rgb", "a", 10, 4.0, 0.8),
            s("icp", "rgbd", "a", 10, 24.0, 0.9),
        ];
        let md = baselines_md(&rows, "pixtrack", &["pixtrack", "keyframes", "icp", "pnp", "hold"]);
        let rgb = md.split("## RGB-D").next().unwrap();
        let lines: Vec<&str> = rgb.lines().filter(|l| l.starts_with("| a |")).collect();
        assert_eq!(lines.len(), 3);
        assert!(
            lines[0].contains("| pixtrack |") && lines[0].ends_with("| 12.0 | 1.00 |"),
            "{}",
            lines[0]
        );
        assert!(
            lines[1].contains("| pnp |") && lines[1].ends_with("| 4.0 | 3.00 |"),
            "{}",
            lines[1]
        );
        assert!(
            lines[2].contains("| hold |") && lines[2].ends_with("| >10000 | <0.01 |"),
            "{}",
            lines[2]
        );
        // no pixtrack row in RGB-D: no ratio there
        let rgbd = md.split("## RGB-D").nth(1).unwrap();
        assert!(
            rgbd.contains("| a | icp | 10 | 0.900 |") && rgbd.contains("| 24.0 | – |"),
            "{rgbd}"
        );
    }
}

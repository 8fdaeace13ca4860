//! Tables people read: the paper's Table 1 layout (objects × {RGB, RGB-D} × {15 %, 20 %} × {ADD, ADD-S}, plus
//! the average) and a second table with AUC, relocalisations, jitter and speed — as Markdown, CSV and LaTeX.
//! Fractions are printed with 3 decimals; jitter in mm and degrees; fps as measured.

use crate::summary::Summary;
use std::fmt::Write;

/// The (mode, method) summaries of one object, looked up by mode.
fn find<'a>(s: &'a [Summary], method: &str, mode: &str, object: &str) -> Option<&'a Summary> {
    s.iter()
        .find(|x| x.method == method && x.mode == mode && x.object == object)
}

/// The eight Table 1 values of one object: RGB then RGB-D, each ADD 15 %, ADD 20 %, ADD-S 15 %, ADD-S 20 %.
fn paper_cells(summaries: &[Summary], method: &str, object: &str) -> [Option<f64>; 8] {
    let mut out = [None; 8];
    for (m, mode) in ["rgb", "rgbd"].iter().enumerate() {
        if let Some(s) = find(summaries, method, mode, object) {
            let v = [s.add_below[2], s.add_below[3], s.adds_below[2], s.adds_below[3]];
            for (i, x) in v.into_iter().enumerate() {
                out[4 * m + i] = Some(x);
            }
        }
    }
    out
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3}")).unwrap_or_else(|| "–".into())
}

/// Published (or any other) Table 1 numbers to print beside ours: per (object, mode) the four fractions ADD 15 %,
/// ADD 20 %, ADD-S 15 %, ADD-S 20 %, read from a CSV with the header `object,mode,add15,add20,adds15,adds20`
/// (fractions 0–1; an empty cell is unknown). The project ships no such file: the paper's numbers were not in
/// any source reachable when this was written, and numbers typed from memory would not be honest.
#[derive(Debug, Clone, Default)]
pub struct Reference {
    /// Row label, e.g. "paper".
    pub label: String,
    cells: std::collections::BTreeMap<(String, String), [Option<f64>; 4]>,
}

impl Reference {
    /// Reads the CSV at `path`; errors name the file, line and column.
    pub fn read(path: &std::path::Path, label: &str) -> crate::Result<Self> {
        let bad =
            |line: usize, what: String| crate::HarnessError::Config(format!("{}: line {line}: {what}", path.display()));
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::HarnessError::Config(format!("{}: {e}", path.display())))?;
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let header: Vec<String> = match lines.next() {
            Some((_, h)) => h.split(',').map(|c| c.trim().to_string()).collect(),
            None => return Err(bad(1, "empty file".into())),
        };
        let want = ["object", "mode", "add15", "add20", "adds15", "adds20"];
        if header != want {
            return Err(bad(1, format!("header must be {}", want.join(","))));
        }
        let mut cells = std::collections::BTreeMap::new();
        for (i, l) in lines {
            let f: Vec<&str> = l.split(',').map(|c| c.trim()).collect();
            if f.len() != 6 {
                return Err(bad(i + 1, format!("{} fields, want 6", f.len())));
            }
            if f[1] != "rgb" && f[1] != "rgbd" {
                return Err(bad(i + 1, format!("mode `{}` (want rgb or rgbd)", f[1])));
            }
            let mut v = [None; 4];
            for k in 0..4 {
                if !f[2 + k].is_empty() {
                    let x: f64 = f[2 + k]
                        .parse()
                        .map_err(|_| bad(i + 1, format!("{}: `{}` is not a number", want[2 + k], f[2 + k])))?;
                    if !(0.0..=1.0).contains(&x) {
                        return Err(bad(i + 1, format!("{}: {x} is not a fraction in 0–1", want[2 + k])));
                    }
                    v[k] = Some(x);
                }
            }
            cells.insert((f[0].to_string(), f[1].to_string()), v);
        }
        Ok(Reference {
            label: label.to_string(),
            cells,
        })
    }

    fn row(&self, object: &str) -> [Option<f64>; 8] {
        let mut out = [None; 8];
        for (m, mode) in ["rgb", "rgbd"].iter().enumerate() {
            if let Some(v) = self.cells.get(&(object.to_string(), mode.to_string())) {
                out[4 * m..4 * m + 4].copy_from_slice(v);
            }
        }
        out
    }
}

fn average_row(cols: &[Vec<f64>]) -> Vec<String> {
    cols.iter()
        .map(|c| {
            cell(if c.is_empty() {
                None
            } else {
                Some(c.iter().sum::<f64>() / c.len() as f64)
            })
        })
        .collect()
}

/// Table 1 layout for one method, as Markdown. Columns: RGB ADD 15 %, ADD 20 %, ADD-S 15 %, ADD-S 20 %, then the
/// same for RGB-D. Rows: objects in `objects` order, then their average (over objects that have the column). With
/// a `reference`, each object's row is followed by the reference's row for it, and the averages by its average.
pub fn paper_table_md(
    summaries: &[Summary],
    method: &str,
    objects: &[String],
    reference: Option<&Reference>,
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "| object | RGB ADD 15% | RGB ADD 20% | RGB ADD-S 15% | RGB ADD-S 20% | RGB-D ADD 15% | RGB-D ADD 20% | RGB-D ADD-S 15% | RGB-D ADD-S 20% |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 8];
    let mut ref_cols: Vec<Vec<f64>> = vec![Vec::new(); 8];
    for obj in objects {
        let mut row = Vec::new();
        for v in paper_cells(summaries, method, obj) {
            if let Some(x) = v {
                cols[row.len()].push(x);
            }
            row.push(cell(v));
        }
        let _ = writeln!(out, "| {obj} | {} |", row.join(" | "));
        if let Some(r) = reference {
            let vals = r.row(obj);
            for (k, v) in vals.iter().enumerate() {
                if let Some(x) = v {
                    ref_cols[k].push(*x);
                }
            }
            let cells: Vec<String> = vals.iter().map(|v| cell(*v)).collect();
            let _ = writeln!(out, "| ↳ {} | {} |", r.label, cells.join(" | "));
        }
    }
    let _ = writeln!(out, "| **average** | {} |", average_row(&cols).join(" | "));
    if let Some(r) = reference {
        let _ = writeln!(
            out,
            "| ↳ {} average | {} |",
            r.label,
            average_row(&ref_cols).join(" | ")
        );
    }
    out
}

/// A value with `prec` decimals; infinite as `∞` (a median over mostly failed frames), NaN or missing as `–`.
pub fn num(v: f64, prec: usize) -> String {
    if v.is_nan() {
        "–".into()
    } else if v.is_infinite() {
        if v > 0.0 { "∞" } else { "−∞" }.into()
    } else {
        format!("{v:.prec$}")
    }
}

/// [`num`] of an optional value.
pub fn opt(v: Option<f64>, prec: usize) -> String {
    v.map(|x| num(x, prec)).unwrap_or_else(|| "–".into())
}

/// The second table: per object and mode, frames, AUC of ADD / ADD-S (0–10 cm) and of PRJ (0–10 px), the medians
/// of ADD, PRJ and the rotation error, the translation error along the viewing ray, relocalisations, failures,
/// jitter and fps, for every method in `summaries`.
pub fn detail_table_md(summaries: &[Summary]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "| method | mode | object | frames | AUC ADD | AUC ADD-S | PRJ-AUC | median ADD (mm) | median PRJ (px) | median rot (°) | along ray (mm) | relocalizations | failures | jitter (mm) | jitter (°) | cache hits | fps |");
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for s in summaries {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.3} | {:.2} | {:.1} |",
            s.method,
            s.mode,
            s.object,
            s.frames,
            s.auc_add,
            s.auc_adds,
            opt(s.auc_prj, 3),
            num(s.median_add_mm, 1),
            opt(s.median_prj_px, 2),
            num(s.median_rot_deg, 2),
            num(s.median_along_ray_mm, 1),
            s.relocalizations,
            s.failures,
            s.jitter_mm,
            s.jitter_deg,
            s.cache_hit_rate,
            s.fps
        );
    }
    out
}

/// One row per (method, mode, object): ADD and ADD-S at 15 % and 20 % of the diameter, AUC, PRJ-AUC and median
/// PRJ, relocalisations — the compact comparison of methods and ablations measured on the same frames.
pub fn compare_table_md(summaries: &[Summary]) -> String {
    let mut out = String::from(
        "| method | mode | object | ADD 15% | ADD 20% | ADD-S 15% | ADD-S 20% | AUC ADD | PRJ-AUC | median PRJ (px) | median rot (°) | failures | relocalizations |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in summaries {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {} | {} |",
            s.method,
            s.mode,
            s.object,
            s.add_below[2],
            s.add_below[3],
            s.adds_below[2],
            s.adds_below[3],
            s.auc_add,
            opt(s.auc_prj, 3),
            opt(s.median_prj_px, 2),
            num(s.median_rot_deg, 2),
            s.failures,
            s.relocalizations
        );
    }
    out
}

/// The per-clip table: one row per (video, object, method, mode), methods in `order` first — ADD(-S) and ADD-S
/// below 15 % / 20 % of the diameter, their AUCs (0–10 cm), median PRJ and PRJ-AUC (0–10 px), median rotation
/// error and ADD, failed frames (with, in brackets, those the tracker could not refine), jitter and fps. A
/// symmetric object's name carries a `†` (its ADD(-S) is ADD-S).
pub fn clips_table_md(summaries: &[Summary], order: &[&str]) -> String {
    let mut rows: Vec<&Summary> = summaries.iter().collect();
    let rank = |m: &str| order.iter().position(|o| *o == m).unwrap_or(order.len());
    rows.sort_by(|a, b| {
        (a.video.as_deref(), &a.object, rank(&a.method), &a.method, &a.mode).cmp(&(
            b.video.as_deref(),
            &b.object,
            rank(&b.method),
            &b.method,
            &b.mode,
        ))
    });
    let mut out = String::new();
    let _ = writeln!(out, "| video | object | method | mode | frames | ADD(-S) 15% | ADD(-S) 20% | ADD-S 15% | ADD-S 20% | AUC ADD(-S) | AUC ADD-S | median PRJ (px) | PRJ-AUC | median rot (°) | median ADD (mm) | failed | jitter (mm) | fps |");
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for s in rows {
        let a = s.add_or_adds_below();
        let failed = if s.tracker_failures > 0 {
            format!("{} ({})", s.failures, s.tracker_failures)
        } else {
            s.failures.to_string()
        };
        let _ = writeln!(
            out,
            "| {} | {}{} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {} | {} | {:.2} | {} |",
            s.video.as_deref().unwrap_or("all"),
            s.object,
            if s.symmetric { " †" } else { "" },
            s.method,
            s.mode,
            s.frames,
            a[2],
            a[3],
            s.adds_below[2],
            s.adds_below[3],
            s.auc_add_or_adds(),
            s.auc_adds,
            opt(s.median_prj_px, 2),
            opt(s.auc_prj, 3),
            num(s.median_rot_deg, 2),
            num(s.median_add_mm, 1),
            failed,
            s.jitter_mm,
            crate::baselines_table::fps_cell(s.fps)
        );
    }
    out
}

/// The per-method summary of a per-clip table: per (method, mode), the mean over its clip-objects of AUC
/// ADD(-S), PRJ-AUC, median PRJ and median rotation error, the failed frames over all frames, and the fps over
/// all frames — the at-a-glance rows of `results/real.md`.
pub fn clips_overview_md(summaries: &[Summary], order: &[&str]) -> String {
    let mut keys: Vec<(String, String)> = summaries.iter().map(|s| (s.method.clone(), s.mode.clone())).collect();
    keys.sort();
    keys.dedup();
    let rank = |m: &str| order.iter().position(|o| *o == m).unwrap_or(order.len());
    keys.sort_by(|a, b| (rank(&a.0), &a.0, &a.1).cmp(&(rank(&b.0), &b.0, &b.1)));
    let mut out = String::from(
        "| method | mode | clip-objects | frames | failed | mean AUC ADD(-S) | mean PRJ-AUC | mean of median PRJ (px) | mean of median rot (°) | fps |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (m, mode) in keys {
        let rows: Vec<&Summary> = summaries.iter().filter(|s| s.method == m && s.mode == mode).collect();
        let n = rows.len() as f64;
        let frames: usize = rows.iter().map(|s| s.frames).sum();
        let failed: usize = rows.iter().map(|s| s.failures).sum();
        let mean = |f: &dyn Fn(&Summary) -> f64| rows.iter().map(|s| f(s)).sum::<f64>() / n;
        let mean_opt =
            |f: &dyn Fn(&Summary) -> Option<f64>| rows.iter().map(|s| f(s)).sum::<Option<f64>>().map(|t| t / n);
        let seconds: f64 = rows
            .iter()
            .map(|s| if s.fps > 0.0 { s.frames as f64 / s.fps } else { 0.0 })
            .sum();
        let _ = writeln!(
            out,
            "| {m} | {mode} | {} | {frames} | {failed} | {:.3} | {} | {} | {} | {} |",
            rows.len(),
            mean(&|s| s.auc_add_or_adds()),
            opt(mean_opt(&|s| s.auc_prj), 3),
            opt(mean_opt(&|s| s.median_prj_px), 2),
            num(mean(&|s| s.median_rot_deg), 2),
            crate::baselines_table::fps_cell(if seconds > 0.0 { frames as f64 / seconds } else { 0.0 })
        );
    }
    out
}

/// All summaries as CSV (one row per method, mode, object, and video for a per-clip summary).
pub fn summaries_csv(summaries: &[Summary]) -> String {
    let mut out = String::from("method,mode,video,object,symmetric,diameter_mm,frames,failures,tracker_failures,relocalizations,add_5,add_10,add_15,add_20,adds_5,adds_10,adds_15,adds_20,auc_add,auc_adds,median_add_mm,median_rot_deg,median_prj_px,auc_prj,median_along_ray_mm,median_across_ray_mm,jitter_mm,jitter_deg,cache_hit_rate,fps\n");
    for s in summaries {
        let f = |a: [f64; 4]| a.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(",");
        let o = |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_default();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{:.4},{:.2},{:.3},{},{},{:.2},{:.2},{:.4},{:.4},{:.3},{:.2}",
            s.method,
            s.mode,
            s.video.as_deref().unwrap_or(""),
            s.object,
            s.symmetric,
            s.diameter_mm,
            s.frames,
            s.failures,
            s.tracker_failures,
            s.relocalizations,
            f(s.add_below),
            f(s.adds_below),
            s.auc_add,
            s.auc_adds,
            s.median_add_mm,
            s.median_rot_deg,
            o(s.median_prj_px, 3),
            o(s.auc_prj, 4),
            s.median_along_ray_mm,
            s.median_across_ray_mm,
            s.jitter_mm,
            s.jitter_deg,
            s.cache_hit_rate,
            s.fps
        );
    }
    out
}

/// Table 1 layout as a LaTeX tabular (booktabs).
pub fn paper_table_tex(summaries: &[Summary], method: &str, objects: &[String]) -> String {
    let mut out = String::from(
        "\\begin{tabular}{lcccccccc}\n\\toprule\n & \\multicolumn{4}{c}{RGB} & \\multicolumn{4}{c}{RGB-D} \\\\\n",
    );
    out.push_str("object & ADD 15\\% & ADD 20\\% & ADD-S 15\\% & ADD-S 20\\% & ADD 15\\% & ADD 20\\% & ADD-S 15\\% & ADD-S 20\\% \\\\\n\\midrule\n");
    for obj in objects {
        let mut row = vec![obj.replace('_', "\\_")];
        for v in paper_cells(summaries, method, obj) {
            row.push(v.map(|x| format!("{x:.3}")).unwrap_or_else(|| "--".into()));
        }
        let _ = writeln!(out, "{} \\\\", row.join(" & "));
    }
    out.push_str("\\bottomrule\n\\end{tabular}\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(mode: &str, object: &str, a15: f64) -> Summary {
        crate::summary::test_summary(mode, object, a15, 1)
    }

    #[test]
    fn paper_layout_with_average_and_missing_cells() {
        let v = vec![s("rgb", "a", 0.5), s("rgb", "b", 0.25), s("rgbd", "a", 1.0)];
        let md = paper_table_md(&v, "pixtrack", &["a".into(), "b".into()], None);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(
            lines[2],
            "| a | 0.500 | 1.000 | 0.500 | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 |"
        );
        assert_eq!(lines[3], "| b | 0.250 | 1.000 | 0.250 | 1.000 | – | – | – | – |");
        assert_eq!(
            lines[4],
            "| **average** | 0.375 | 1.000 | 0.375 | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 |"
        );
        assert!(paper_table_tex(&v, "pixtrack", &["a".into()]).contains("a & 0.500"));
        assert_eq!(summaries_csv(&v).lines().count(), 4);
    }

    #[test]
    fn reference_rows_beside_ours_and_bad_reference_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("paper.csv");
        std::fs::write(&p, "object,mode,add15,add20,adds15,adds20\na,rgb,0.9,0.95,,1.0\n").unwrap();
        let r = Reference::read(&p, "paper").unwrap();
        let v = vec![s("rgb", "a", 0.5)];
        let md = paper_table_md(&v, "pixtrack", &["a".into()], Some(&r));
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[3], "| ↳ paper | 0.900 | 0.950 | – | 1.000 | – | – | – | – |");
        assert_eq!(
            lines[5],
            "| ↳ paper average | 0.900 | 0.950 | – | 1.000 | – | – | – | – |"
        );
        std::fs::write(&p, "object,mode,add15,add20,adds15,adds20\na,rgb,93,0.95,,1.0\n").unwrap();
        let e = Reference::read(&p, "paper").unwrap_err().to_string();
        assert!(e.contains("paper.csv: line 2: add15: 93"), "{e}");
        std::fs::write(&p, "object,mode,add\n").unwrap();
        assert!(Reference::read(&p, "paper")
            .unwrap_err()
            .to_string()
            .contains("line 1: header"));
    }
}

//! `volley report --stress`: every stress case ([`crate::stress`]) through
//! every chosen accelerator, one row each with the protocol's error columns
//! against the f64 reference, the robustness counts (leaks, self-hits, hits
//! that must not happen) and the throughput, so robustness is read against
//! run time.

use super::Row;
use crate::accel::AccelError;
use crate::accel::build_accelerator;
use crate::bvh::BuildParams;
use crate::measure;
use crate::reference::Reference;
use crate::stress::{StressCase, StressScore, score};
use serde_json::Value;

/// One accelerator on one stress case: the report row (the case name as
/// `scene`, `"stress"` as `rays`) and the robustness counts.
#[derive(Clone, Debug, PartialEq)]
pub struct StressRow {
    pub row: Row,
    pub score: StressScore,
}

impl StressRow {
    /// PROTOCOL.md's row plus `leaks` (rays that must hit and missed),
    /// `must_hit`, `self_hits` of `leaving`, `forbidden_hits` of `must_miss`
    /// (rays that must miss and hit) and `non_finite` (hits with a NaN or infinite value).
    pub fn to_json(&self) -> Value {
        let mut v = self.row.to_json();
        let s = &self.score;
        let o = v.as_object_mut().expect("rows are objects");
        o.insert("leaks".into(), s.leaks.into());
        o.insert("must_hit".into(), s.must_hit.into());
        o.insert("self_hits".into(), s.self_hits.into());
        o.insert("leaving".into(), s.leaving.into());
        o.insert("must_miss".into(), s.must_miss.into());
        o.insert("forbidden_hits".into(), s.forbidden_hits.into());
        o.insert("non_finite".into(), s.non_finite.into());
        v
    }
}

/// All rows as a JSON array.
pub fn to_json(rows: &[StressRow]) -> String {
    let v: Vec<Value> = rows.iter().map(StressRow::to_json).collect();
    serde_json::to_string_pretty(&v).expect("rows serialize")
}

/// Measures every accelerator on every case (`runs` timed runs on `threads`
/// threads each). `progress` is called once per row with the case and
/// accelerator names.
pub fn run(
    cases: &[StressCase],
    accels: &[String],
    runs: usize,
    threads: usize,
    mut progress: impl FnMut(&str, &str),
) -> Result<Vec<StressRow>, AccelError> {
    let mut rows = Vec::new();
    for case in cases {
        let reference = Reference::new(&case.tris);
        let refs = measure::reference_hits(&reference, &case.rays);
        let scene = case.scene();
        for name in accels {
            progress(&case.name, name);
            let accel = build_accelerator(name, &scene, BuildParams::default())?;
            let m = measure::measure(accel.as_ref(), &case.rays, &refs, runs, threads, None);
            rows.push(StressRow {
                row: Row::new(&case.name, "stress", accel.as_ref(), threads, &m),
                score: score(case, &m.hits, &refs),
            });
        }
    }
    Ok(rows)
}

fn sci(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.is_finite() {
        format!("{x:.1e}")
    } else {
        "-".into()
    }
}

/// Robustness counts as `n/of` (`-` when the case has no such rays).
fn of(n: usize, of: usize) -> String {
    if of == 0 {
        "-".into()
    } else {
        format!("{n}/{of}")
    }
}

/// The per-case table: case, rays, accelerator, hit/miss disagreements and
/// wrong triangles (counts), leaks of the must-hit rays, self-hits of the
/// rays leaving a surface, hits of the must-miss rays, NaN hits, the largest
/// relative t error, and Mrays/s (median).
pub fn table(rows: &[StressRow]) -> String {
    let w = rows
        .iter()
        .map(|r| r.row.accelerator.len())
        .max()
        .unwrap_or(11)
        .max(11);
    let cw = rows
        .iter()
        .map(|r| r.row.scene.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let mut out = format!(
        "{:<cw$} {:>8} {:<w$} {:>8} {:>9} {:>15} {:>13} {:>13} {:>5} {:>9} {:>8}\n",
        "case",
        "rays",
        "accelerator",
        "hit/miss",
        "wrong tri",
        "leaks",
        "self-hits",
        "must-miss hit",
        "NaN",
        "t err max",
        "Mrays/s"
    );
    let mut last = String::new();
    for r in rows {
        let s = &r.score;
        let case = if r.row.scene == last {
            String::new()
        } else {
            r.row.scene.clone()
        };
        last = r.row.scene.clone();
        out.push_str(&format!(
            "{:<cw$} {:>8} {:<w$} {:>8} {:>9} {:>15} {:>13} {:>13} {:>5} {:>9} {:>8.2}\n",
            case,
            r.row.count,
            r.row.accelerator,
            s.errors.hitmiss,
            s.errors.wrong_triangle,
            of(s.leaks, s.must_hit),
            of(s.self_hits, s.leaving),
            of(s.forbidden_hits, s.must_miss),
            s.non_finite,
            sci(s.errors.t_err_max),
            r.row.mrays_median,
        ));
    }
    out
}

/// Totals per accelerator over all cases: rays, hit/miss, wrong triangles,
/// leaks, self-hits, must-miss hits, NaN hits, the largest t error and the
/// throughput over all rays (total rays / total median time).
pub fn summary(rows: &[StressRow]) -> String {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.row.accelerator.as_str()) {
            names.push(&r.row.accelerator);
        }
    }
    let w = names.iter().map(|n| n.len()).max().unwrap_or(11).max(11);
    let mut out = format!(
        "{:<w$} {:>9} {:>8} {:>9} {:>15} {:>13} {:>13} {:>5} {:>9} {:>8}\n",
        "accelerator",
        "rays",
        "hit/miss",
        "wrong tri",
        "leaks",
        "self-hits",
        "must-miss hit",
        "NaN",
        "t err max",
        "Mrays/s"
    );
    for name in names {
        let mut t = StressScore::default();
        let (mut rays, mut secs) = (0usize, 0f64);
        for r in rows.iter().filter(|r| r.row.accelerator == name) {
            let s = &r.score;
            rays += r.row.count;
            secs += r.row.count as f64 / (r.row.mrays_median * 1e6);
            t.errors.hitmiss += s.errors.hitmiss;
            t.errors.wrong_triangle += s.errors.wrong_triangle;
            t.errors.t_err_max = t.errors.t_err_max.max(s.errors.t_err_max);
            t.leaks += s.leaks;
            t.must_hit += s.must_hit;
            t.self_hits += s.self_hits;
            t.leaving += s.leaving;
            t.forbidden_hits += s.forbidden_hits;
            t.must_miss += s.must_miss;
            t.non_finite += s.non_finite;
        }
        out.push_str(&format!(
            "{:<w$} {:>9} {:>8} {:>9} {:>15} {:>13} {:>13} {:>5} {:>9} {:>8.2}\n",
            name,
            rays,
            t.errors.hitmiss,
            t.errors.wrong_triangle,
            of(t.leaks, t.must_hit),
            of(t.self_hits, t.leaving),
            of(t.forbidden_hits, t.must_miss),
            t.non_finite,
            sci(t.errors.t_err_max),
            rays as f64 / secs / 1e6,
        ));
    }
    out
}

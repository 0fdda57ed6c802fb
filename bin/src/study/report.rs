//! The study's outputs: the Table-2-like text table and the JSON document.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use hips_study::{ErrorStats, StudyReport};
use serde_json::{json, Map, Value};

/// The paper's Table 2 values (mean, 3σ), for the table's reference column.
fn paper_value(method: &str) -> Option<(f64, f64)> {
    match method {
        "standard" => Some((16.5, 1.72)),
        "static_paper" => Some((6.39, 9.30)),
        "online_paper" => Some((1.30, 0.80)),
        _ => None,
    }
}

/// A table like the paper's Table 2 for one seed.
pub fn table(report: &StudyReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "variant {}, seed {}: {} targets kept ({} unreachable, {} not visible), preplan {} poses ({} observed; static fit RMS {:.3}/{:.3} px)",
        report.variant,
        report.seed,
        report.targets.len(),
        report.unreachable.len(),
        report.not_visible.len(),
        report.preplan.poses,
        report.preplan.observed,
        report.preplan.static_rms_px[0],
        report.preplan.static_rms_px[1],
    );
    let _ = writeln!(
        s,
        "{:<18} {:>5} {:>10} {:>9} {:>9} {:>8}   {:>16}",
        "method", "count", "mean_mm", "3σ_mm", "max_mm", "failed", "paper mean / 3σ"
    );
    for m in &report.methods {
        let paper = paper_value(&m.name)
            .map(|(a, b)| format!("{a:.2} / {b:.2}"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{:<18} {:>5} {:>10.3} {:>9.3} {:>9.3} {:>8}   {:>16}",
            m.name,
            m.stats.count,
            m.stats.mean_mm,
            m.stats.sigma3_mm,
            m.stats.max_mm,
            m.failures.len(),
            paper
        );
    }
    s
}

/// Mean over seeds of each method's mean, 3σ and max (mm), and the largest max.
pub fn summary_over_seeds(reports: &[StudyReport]) -> BTreeMap<String, [f64; 4]> {
    let mut acc: BTreeMap<String, Vec<ErrorStats>> = BTreeMap::new();
    for r in reports {
        for m in &r.methods {
            acc.entry(m.name.clone()).or_default().push(m.stats.clone());
        }
    }
    acc.into_iter()
        .map(|(name, v)| {
            let n = v.len().max(1) as f64;
            let mean = v.iter().map(|s| s.mean_mm).sum::<f64>() / n;
            let s3 = v.iter().map(|s| s.sigma3_mm).sum::<f64>() / n;
            let max = v.iter().map(|s| s.max_mm).sum::<f64>() / n;
            let worst = v.iter().map(|s| s.max_mm).fold(0.0, f64::max);
            (name, [mean, s3, max, worst])
        })
        .collect()
}

/// The mean-over-seeds table.
pub fn summary_table(reports: &[StudyReport]) -> String {
    let mut s = String::new();
    let seeds: Vec<String> = reports.iter().map(|r| r.seed.to_string()).collect();
    let _ = writeln!(
        s,
        "mean over {} seeds ({}):",
        reports.len(),
        seeds.join(", ")
    );
    let _ = writeln!(
        s,
        "{:<18} {:>10} {:>9} {:>9} {:>12}",
        "method", "mean_mm", "3σ_mm", "max_mm", "worst_max_mm"
    );
    // Keep the run order of the methods.
    let summary = summary_over_seeds(reports);
    if let Some(first) = reports.first() {
        for m in &first.methods {
            if let Some(v) = summary.get(&m.name) {
                let _ = writeln!(
                    s,
                    "{:<18} {:>10.3} {:>9.3} {:>9.3} {:>12.3}",
                    m.name, v[0], v[1], v[2], v[3]
                );
            }
        }
    }
    s
}

/// The JSON object of one seed: `{"variant", "seed", "targets": n, "methods": {name: {"mean_mm",
/// "sigma3_mm", "max_mm", "errors_mm", …}}, …}`.
pub fn seed_json(report: &StudyReport) -> Value {
    let mut methods = Map::new();
    for m in &report.methods {
        methods.insert(
            m.name.clone(),
            json!({
                "mean_mm": m.stats.mean_mm,
                "sigma3_mm": m.stats.sigma3_mm,
                "max_mm": m.stats.max_mm,
                "errors_mm": m.errors_mm,
                "failures": m.failures,
                "missed_samples": m.missed_samples,
            }),
        );
    }
    json!({
        "variant": report.variant,
        "seed": report.seed,
        "targets": report.targets.len(),
        "target_grid_indices": report.targets.iter().map(|t| t.grid_index).collect::<Vec<_>>(),
        "unreachable": report.unreachable,
        "not_visible": report.not_visible,
        "preplan": report.preplan,
        "methods": Value::Object(methods),
        "trace": report.trace,
    })
}

/// The JSON document: one seed's object, or `{"runs": [...], "mean_over_seeds": {...}}`.
pub fn document(reports: &[StudyReport]) -> Value {
    if let [one] = reports {
        return seed_json(one);
    }
    let mut summary = Map::new();
    for (name, v) in summary_over_seeds(reports) {
        summary.insert(
            name,
            json!({"mean_mm": v[0], "sigma3_mm": v[1], "max_mm": v[2], "worst_max_mm": v[3]}),
        );
    }
    json!({
        "variant": reports.first().map(|r| r.variant.clone()),
        "seeds": reports.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "runs": reports.iter().map(seed_json).collect::<Vec<_>>(),
        "mean_over_seeds": {"methods": Value::Object(summary)},
    })
}

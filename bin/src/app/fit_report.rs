//! The report of a Static fit, shared by `hips calibrate` and `hips refit`: the models written
//! atomically, `report.json` and `report.txt` (RMS, samples per camera, image coverage,
//! condition number, parameter sigmas), and the paper's Fig. 7/11 plots of observed against
//! predicted fiducial positions (`residuals-left.png`, `residuals-right.png`).

use std::path::Path;

use anyhow::{Context, Result};
use hips::camera::{CameraModel, ModelFile, ModelKind};
use hips::coverage::{image_coverage, ImageCoverage};
use hips::estimate::{FitResult, Sample};
use nalgebra::Vector2;
use plotters::prelude::*;

use crate::plot::{draw_legend, plot_err, write_png};
use serde_json::{json, Value};

/// The image grid coverage is counted on (columns, rows).
pub const COVERAGE_GRID: (u32, u32) = (8, 6);

/// Camera names in index order.
pub const SIDES: [&str; 2] = ["left", "right"];

/// A model's image size (columns, rows); (0, 0) when the model file does not give it.
pub fn image_size(model: &CameraModel) -> (u32, u32) {
    model.image_size.map(|[w, h]| (w, h)).unwrap_or((0, 0))
}

/// Coverage of each camera's image by the observed pixels of `samples`.
pub fn coverage_of(samples: &[Vec<Sample>; 2], models: &[CameraModel; 2]) -> [ImageCoverage; 2] {
    let cov = |k: usize| {
        let px: Vec<Vector2<f64>> = samples[k].iter().map(|s| s.pixel).collect();
        image_coverage(&px, image_size(&models[k]), COVERAGE_GRID)
    };
    [cov(0), cov(1)]
}

/// Write `left.cahvor`/`right.cahvor` (or `.cahvore`) into `dir` as one pair, with the
/// manifest `models.json` (see [`super::durable`]: a crash cannot leave a mismatched pair
/// that is used).
pub fn write_models(dir: &Path, fits: &[FitResult; 2], comment: &str) -> Result<()> {
    let mut names = Vec::new();
    let mut texts = Vec::new();
    for (fit, side) in fits.iter().zip(SIDES) {
        let ext = match fit.model.kind {
            ModelKind::Cahvore { .. } => "cahvore",
            _ => "cahvor",
        };
        names.push(format!("{side}.{ext}"));
        let mut file = ModelFile::new(fit.model.clone());
        file.comment = vec![format!("{comment}, {side} camera, metres")];
        texts.push(
            file.to_text()
                .with_context(|| format!("the {side} model"))?,
        );
    }
    super::durable::write_model_pair(dir, [&names[0], &names[1]], [&texts[0], &texts[1]])
        .with_context(|| format!("writing the model pair into {}", dir.display()))
}

fn camera_json(fit: &FitResult, samples: usize, coverage: &ImageCoverage) -> Value {
    let sigmas = fit.sigmas();
    let params: serde_json::Map<String, Value> = fit
        .param_names
        .iter()
        .zip(sigmas.iter())
        .map(|(n, s)| (n.clone(), json!(s)))
        .collect();
    json!({
        "samples": samples,
        "used": fit.used,
        "rejected": fit.rejected.len(),
        "rms_px": fit.rms_px,
        "sigma_px": fit.sigma_px,
        "condition_number": fit.condition_number,
        "coverage_cells": coverage.cell_fraction,
        "coverage_hull": coverage.hull_area_fraction,
        "param_sigmas": params,
    })
}

/// The report as JSON: per camera samples, RMS, σ̂, condition number, coverage and parameter
/// sigmas (units of each parameter: m, rad, px), plus `extra` keys.
pub fn report_json(
    fits: &[FitResult; 2],
    samples: &[Vec<Sample>; 2],
    coverage: &[ImageCoverage; 2],
    extra: Value,
) -> Value {
    let mut doc = json!({
        "rms_px": [fits[0].rms_px, fits[1].rms_px],
        "samples": [samples[0].len(), samples[1].len()],
        "coverage_grid": [COVERAGE_GRID.0, COVERAGE_GRID.1],
        "left": camera_json(&fits[0], samples[0].len(), &coverage[0]),
        "right": camera_json(&fits[1], samples[1].len(), &coverage[1]),
    });
    if let (Some(d), Value::Object(e)) = (doc.as_object_mut(), extra) {
        d.extend(e);
    }
    doc
}

/// The short text summary.
pub fn report_text(
    fits: &[FitResult; 2],
    samples: &[Vec<Sample>; 2],
    coverage: &[ImageCoverage; 2],
) -> String {
    let mut out = String::new();
    for k in 0..2 {
        let f = &fits[k];
        out.push_str(&format!(
            "  {:5}: {} samples, RMS {:.3} px, σ̂ {:.3} px, condition {:.3e}, coverage {:.0} % of \
             {}×{} cells, hull {:.0} % of the image\n",
            SIDES[k],
            samples[k].len(),
            f.rms_px,
            f.sigma_px,
            f.condition_number,
            100.0 * coverage[k].cell_fraction,
            COVERAGE_GRID.0,
            COVERAGE_GRID.1,
            100.0 * coverage[k].hull_area_fraction,
        ));
        let sig = f.sigmas();
        let c: Vec<String> = f
            .param_names
            .iter()
            .zip(sig.iter())
            .filter(|(n, _)| n.starts_with('c') || n.starts_with("rot"))
            .map(|(n, s)| format!("{n} ±{s:.2e}"))
            .collect();
        if !c.is_empty() {
            out.push_str(&format!("         pose sigmas: {}\n", c.join(", ")));
        }
    }
    out
}

/// The paper's Fig. 7/11 for one camera: observed fiducial pixels (dots) and the fitted
/// model's predictions of the nominal FK points (crosses), joined by their residual, over the
/// whole image (v down as in the image).
pub fn residual_plot(path: &Path, title: &str, samples: &[Sample], fit: &FitResult) -> Result<()> {
    let (w, h) = image_size(&fit.model);
    let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
    let observed: Vec<(f64, f64)> = samples.iter().map(|s| (s.pixel.x, s.pixel.y)).collect();
    let predicted: Vec<Option<(f64, f64)>> = samples
        .iter()
        .zip(&fit.residuals_px)
        .map(|(s, r)| r.map(|r| (s.pixel.x + r.x, s.pixel.y + r.y)))
        .collect();
    write_png(path, (800, 640), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..w - 0.5, h - 0.5..-0.5f64)
            .map_err(plot_err("axes"))?;
        chart
            .configure_mesh()
            .x_desc("u (px)")
            .y_desc("v (px)")
            .draw()
            .map_err(plot_err("mesh"))?;
        let red = RGBColor(214, 39, 40);
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(
                observed
                    .iter()
                    .zip(&predicted)
                    .filter_map(|(o, p)| p.map(|p| PathElement::new(vec![*o, p], BLACK.mix(0.6)))),
            )
            .map_err(plot_err("residuals"))?;
        chart
            .draw_series(observed.iter().map(|p| Circle::new(*p, 3, blue.filled())))
            .map_err(plot_err("observed"))?
            .label("observed")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, blue.filled()));
        chart
            .draw_series(
                predicted
                    .iter()
                    .flatten()
                    .map(|p| Cross::new(*p, 4, red.stroke_width(1))),
            )
            .map_err(plot_err("predicted"))?
            .label("predicted (fitted model, nominal FK)")
            .legend(move |(x, y)| Cross::new((x + 10, y), 4, red.stroke_width(1)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Write everything of a fit into `dir`: models, `report.json`, `report.txt`, both plots.
/// Returns the report text.
pub fn write_fit_report(
    dir: &Path,
    what: &str,
    fits: &[FitResult; 2],
    samples: &[Vec<Sample>; 2],
    extra: Value,
) -> Result<(Value, String)> {
    let coverage = coverage_of(samples, &[fits[0].model.clone(), fits[1].model.clone()]);
    write_models(dir, fits, what)?;
    let doc = report_json(fits, samples, &coverage, extra);
    let text = report_text(fits, samples, &coverage);
    let json_path = dir.join("report.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    let text_path = dir.join("report.txt");
    std::fs::write(&text_path, format!("{what}\n{text}"))
        .with_context(|| format!("writing {}", text_path.display()))?;
    for k in 0..2 {
        let path = dir.join(format!("residuals-{}.png", SIDES[k]));
        residual_plot(
            &path,
            &format!("{what}: {} camera, observed vs predicted", SIDES[k]),
            &samples[k],
            &fits[k],
        )?;
    }
    Ok((doc, text))
}

//! PNG plots of the study with `plotters` (bitmap backend, system sans-serif font through
//! fontconfig): terminal error per target per method (the paper's Fig. 5) and the newest
//! sample's image-plane residual against the sample number for one target (Fig. 9).

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

const PALETTE: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn plot_err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow!("plotting {what}: {e:?}")
}

/// Terminal error (mm) per target index, one series per method (name, errors in target order).
pub fn errors_per_target(path: &Path, title: &str, series: &[(String, Vec<f64>)]) -> Result<()> {
    let n = series.iter().map(|s| s.1.len()).max().unwrap_or(0);
    let top = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(1.0, f64::max)
        * 1.1;
    let root = BitMapBackend::new(path, (960, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err("background"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(n.max(1) as f64 + 1.0), 0f64..top)
        .map_err(plot_err("axes"))?;
    chart
        .configure_mesh()
        .x_desc("target index")
        .y_desc("terminal error (mm)")
        .draw()
        .map_err(plot_err("mesh"))?;
    for (k, (name, errors)) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64)> = errors
            .iter()
            .enumerate()
            .map(|(i, e)| ((i + 1) as f64, *e))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(plot_err(name))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
            .map_err(plot_err(name))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(plot_err("legend"))?;
    root.present()
        .map_err(|e| anyhow!("writing {}: {e:?}", path.display()))?;
    Ok(())
}

/// Image-plane residual (px) of the newest sample against the sample number, one series per
/// camera (name, residuals of samples 1…m).
pub fn newest_residuals(path: &Path, title: &str, series: &[(String, Vec<f64>)]) -> Result<()> {
    let n = series.iter().map(|s| s.1.len()).max().unwrap_or(0);
    let top = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(0.5, f64::max)
        * 1.15;
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err("background"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(n.max(1) as f64 + 1.0), 0f64..top)
        .map_err(plot_err("axes"))?;
    chart
        .configure_mesh()
        .x_desc("transition sample number")
        .y_desc("newest-sample residual (px)")
        .draw()
        .map_err(plot_err("mesh"))?;
    for (k, (name, r)) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64)> = r
            .iter()
            .enumerate()
            .map(|(i, e)| ((i + 1) as f64, *e))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(plot_err(name))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
            .map_err(plot_err(name))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err("legend"))?;
    root.present()
        .map_err(|e| anyhow!("writing {}: {e:?}", path.display()))?;
    Ok(())
}

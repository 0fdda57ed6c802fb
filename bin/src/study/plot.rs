//! PNG plots of the study: terminal error per target per method (the paper's Fig. 5) and the
//! newest sample's image-plane residual against the sample number for one target (Fig. 9).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::SeriesLabelPosition;

use crate::plot::{line_chart, ChartStyle};

/// Terminal error (mm) per target index, one series per method (name, errors in target order).
pub fn errors_per_target(path: &Path, title: &str, series: &[(String, Vec<f64>)]) -> Result<()> {
    let style = ChartStyle {
        title,
        size: (960, 540),
        caption_px: 22,
        x_desc: "target index",
        y_desc: "terminal error (mm)",
        y_floor: 1.0,
        headroom: 1.1,
        legend: SeriesLabelPosition::UpperRight,
    };
    line_chart(path, &style, series)
}

/// Image-plane residual (px) of the newest sample against the sample number, one series per
/// camera (name, residuals of samples 1…m).
pub fn newest_residuals(path: &Path, title: &str, series: &[(String, Vec<f64>)]) -> Result<()> {
    let style = ChartStyle {
        title,
        size: (800, 500),
        caption_px: 20,
        x_desc: "transition sample number",
        y_desc: "newest-sample residual (px)",
        y_floor: 0.5,
        headroom: 1.15,
        legend: SeriesLabelPosition::UpperRight,
    };
    line_chart(path, &style, series)
}

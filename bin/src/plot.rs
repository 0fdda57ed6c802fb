//! PNG plots for every command, with `plotters`.
//!
//! plotters draws into an RGB buffer (`BitMapBackend::with_buffer`); the labels use the font
//! shipped in the repository (DejaVu Sans, `bin/assets/fonts/`, registered as `"sans-serif"`),
//! so plots look the same on every machine and need no system font library; `image` writes the
//! PNG atomically (a temporary file, then a rename). Use [`write_png`] for any plot, or
//! [`line_chart`] for the common case of numbered series.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// The labels' font (DejaVu Sans; licence in `bin/assets/fonts/LICENSE-DejaVu.txt`).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Series colours, in order.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// A drawing area over the in-memory bitmap.
pub type Canvas<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Maps a plotters error (which is not `Send`) to an error naming what was being drawn.
pub fn plot_err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow!("plotting {what}: {e:?}")
}

fn register() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        [FontStyle::Normal, FontStyle::Bold]
            .into_iter()
            .all(|style| register_font("sans-serif", style, FONT).is_ok())
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!(
            "the built-in plot font (DejaVu Sans) could not be loaded"
        ))
    }
}

/// Draws a `size` = (width, height) px plot with `draw` on a white canvas and writes it to
/// `path` as PNG (atomically).
pub fn write_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
where
    F: for<'a> FnOnce(&Canvas<'a>) -> Result<()>,
{
    register()?;
    let (w, h) = size;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err("background"))?;
        draw(&root)?;
        root.present().map_err(plot_err("the canvas"))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| anyhow!("plot buffer of the wrong size for {w}×{h}"))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plot.png".into());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The look of a [`line_chart`].
#[derive(Debug, Clone)]
pub struct ChartStyle<'s> {
    /// Title at the top.
    pub title: &'s str,
    /// Size (px).
    pub size: (u32, u32),
    /// Title font size (px).
    pub caption_px: u32,
    /// X axis label.
    pub x_desc: &'s str,
    /// Y axis label.
    pub y_desc: &'s str,
    /// The y axis reaches at least this far, whatever the data.
    pub y_floor: f64,
    /// Headroom above the largest value, as a factor (e.g. 1.1).
    pub headroom: f64,
    /// Where the legend goes.
    pub legend: SeriesLabelPosition,
}

/// A chart of numbered series (values 1…n on x), one line with dots per (name, values).
/// The project's legend: the chart's series labels in a white box with a black border at
/// `position`.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(plot_err("legend"))
}

pub fn line_chart(path: &Path, style: &ChartStyle, series: &[(String, Vec<f64>)]) -> Result<()> {
    let n = series.iter().map(|s| s.1.len()).max().unwrap_or(0);
    let top = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .filter(|v| v.is_finite())
        .fold(style.y_floor, f64::max)
        * style.headroom;
    write_png(path, style.size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(style.title, ("sans-serif", style.caption_px))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..(n.max(1) as f64 + 1.0), 0f64..top)
            .map_err(plot_err("axes"))?;
        chart
            .configure_mesh()
            .x_desc(style.x_desc)
            .y_desc(style.y_desc)
            .draw()
            .map_err(plot_err("mesh"))?;
        for (k, (name, values)) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> = values
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(i, v)| ((i + 1) as f64, *v))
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
        draw_legend(&mut chart, style.legend.clone())?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_chart_writes_a_png_with_ink_on_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("chart.png");
        let style = ChartStyle {
            title: "test chart",
            size: (320, 200),
            caption_px: 16,
            x_desc: "x",
            y_desc: "y",
            y_floor: 1.0,
            headroom: 1.1,
            legend: SeriesLabelPosition::UpperRight,
        };
        let series = vec![("a".to_string(), vec![1.0, 3.0, f64::NAN, 2.0])];
        line_chart(&path, &style, &series).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (320, 200));
        let dark = img
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 100))
            .count();
        let red = img
            .pixels()
            .filter(|p| p.0[0] > 180 && p.0[1] < 80 && p.0[2] < 80)
            .count();
        assert!(dark > 200, "text and axes drawn ({dark} dark px)");
        assert!(red > 50, "the series drawn ({red} red px)");
        assert!(!dir.path().join(".chart.png.tmp").exists());
    }
}

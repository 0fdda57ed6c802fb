//! `hips model export` (mrcal `.cameramodel`, ROS `camera_info` YAML) and `hips model import`
//! (mrcal `.cameramodel` → JPL file).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use hips::camera::cameramodel::{lensmodel_name, read_cameramodel, write_cameramodel};
use hips::camera::ros::{camera_info_yaml, PlumbBob};
use hips::camera::{CameraModel, ModelFile};
use nalgebra::Vector2;

/// Skew (rad) above which a model is "skewed": mrcal cannot represent it.
const SKEW_TOLERANCE_RAD: f64 = 1e-9;
/// Grid (per side) of the ROS fit and of the skew check.
const GRID: usize = 41;

/// The format of `hips model export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// mrcal `.cameramodel` (LENSMODEL_CAHVOR / LENSMODEL_CAHVORE_linearity=L), exact for
    /// models without skew.
    Mrcal,
    /// ROS `camera_info` YAML: pinhole + plumb_bob fitted over the whole image.
    Ros,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// What to write.
    #[arg(long, value_enum)]
    format: ExportFormat,
    /// The JPL model file (`.cahvor` / `.cahvore`).
    model: PathBuf,
    /// Output file (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Image size `W,H` (px) when the file has no `Dimensions` line (overrides it).
    #[arg(long, value_name = "W,H")]
    size: Option<String>,
    /// mrcal: drop the H/V skew (as mrcal's own reader does) instead of refusing the model;
    /// the largest pixel change over the image is printed.
    #[arg(long)]
    drop_skew: bool,
    /// ROS: `camera_name` (default: the file's stem).
    #[arg(long)]
    name: Option<String>,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The mrcal `.cameramodel` (LENSMODEL_PINHOLE, LENSMODEL_CAHVOR or
    /// LENSMODEL_CAHVORE_linearity=L).
    file: PathBuf,
    /// Output JPL model file (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn parse_size(s: &str) -> anyhow::Result<[u32; 2]> {
    let parts: Vec<&str> = s.split([',', 'x']).map(str::trim).collect();
    match parts.as_slice() {
        [w, h] => {
            let w: u32 = w.parse().with_context(|| format!("--size {s}: width"))?;
            let h: u32 = h.parse().with_context(|| format!("--size {s}: height"))?;
            if w == 0 || h == 0 {
                bail!("--size {s}: width and height must be positive");
            }
            Ok([w, h])
        }
        _ => bail!("--size {s}: expected W,H (e.g. 640,480)"),
    }
}

fn emit(out: Option<&Path>, text: &str) -> anyhow::Result<()> {
    match out {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display())),
        None => {
            std::io::stdout().write_all(text.as_bytes())?;
            Ok(())
        }
    }
}

/// Largest pixel difference between `a` and `b` over a grid of `a`'s image: each grid
/// pixel's ray through `a`, 10 world units out, projected by `b`.
pub fn largest_pixel_change(a: &CameraModel, b: &CameraModel, size: [u32; 2]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..GRID {
        for j in 0..GRID {
            let q = Vector2::new(
                -0.5 + f64::from(size[0]) * i as f64 / (GRID - 1) as f64,
                -0.5 + f64::from(size[1]) * j as f64 / (GRID - 1) as f64,
            );
            let Ok(ray) = a.unproject(&q) else { continue };
            if let Ok(q2) = b.project(&(ray.origin + 10.0 * ray.direction)) {
                worst = worst.max((q2 - q).norm());
            }
        }
    }
    worst
}

/// Run `hips model export`.
pub fn export(a: &ExportArgs) -> anyhow::Result<()> {
    let file = ModelFile::read(&a.model)?;
    let model = file.model;
    let size = match (&a.size, model.image_size) {
        (Some(s), _) => parse_size(s)?,
        (None, Some(s)) => s,
        (None, None) => bail!(
            "{}: no Dimensions line; give the image size with --size W,H",
            a.model.display()
        ),
    };
    let source = a.model.display().to_string();
    let text = match a.format {
        ExportFormat::Mrcal => {
            let (mr, skew) = model.to_mrcal()?;
            let mut comment = vec![format!(
                "exported by hips from {source} ({}); world unit as in that file",
                lensmodel_name(mr.kind)
            )];
            if skew.abs() > SKEW_TOLERANCE_RAD {
                let back = mr.to_model()?;
                let change = largest_pixel_change(&model, &back, size);
                if !a.drop_skew {
                    bail!(
                        "{source}: the model has H/V skew {:.6}° ({skew:e} rad), which mrcal \
                         cannot represent (dropping it moves pixels by up to {change:.4} px); \
                         pass --drop-skew to export it without",
                        skew.to_degrees()
                    );
                }
                eprintln!(
                    "dropped H/V skew {:.6}° ({skew:e} rad): pixels move by up to {change:.4} px \
                     over the {}x{} image",
                    skew.to_degrees(),
                    size[0],
                    size[1]
                );
                comment.push(format!(
                    "H/V skew {skew:e} rad dropped: up to {change:.4} px change"
                ));
            }
            write_cameramodel(&mr, size, &comment)
        }
        ExportFormat::Ros => {
            let fit = PlumbBob::fit(&model, size, GRID)?;
            eprintln!(
                "plumb_bob approximation of {source} over {}x{} px ({} grid pixels): RMS {:.4} px, \
                 max {:.4} px",
                size[0], size[1], fit.points, fit.rms_px, fit.max_px
            );
            let name = match &a.name {
                Some(n) => n.clone(),
                None => a
                    .model
                    .file_stem()
                    .map_or("camera".into(), |s| s.to_string_lossy().into_owned()),
            };
            format!(
                "# exported by hips from {source}\n{}",
                camera_info_yaml(&fit, &name)
            )
        }
    };
    emit(a.out.as_deref(), &text)
}

/// Run `hips model import`.
pub fn import(a: &ImportArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&a.file)
        .with_context(|| format!("reading {}", a.file.display()))?;
    let f = read_cameramodel(&text, &a.file)?;
    let mut out = ModelFile::new(f.model);
    out.comment = vec![format!(
        "imported by hips from {} ({}); world unit as in that file",
        a.file.display(),
        lensmodel_name(f.mrcal.kind)
    )];
    eprintln!(
        "{}: {} read",
        a.file.display(),
        lensmodel_name(f.mrcal.kind)
    );
    emit(a.out.as_deref(), &out.to_text()?)
}

//! What the commands that move an arm share: loading a folder of fitted models, asking before
//! the first motion of a real arm, and turning what the user gave into a [`Target`] (pixels in
//! both images, a target board's cues and offsets, or a natural feature picked in the left
//! image and matched in the right by stereo correlation).

use std::io::{BufRead, Write};
use std::path::Path;

use anyhow::{bail, Context, Result};
use hips::camera::{CameraModel, ModelFile};
use hips::hardware::StereoCamera;
use hips::target::{StereoPixel, Target};
use image::GrayImage;
use nalgebra::{Vector2, Vector3};
use vision::apriltag::{AprilTagConfig, AprilTagTracker};
use vision::stereo::{correlate, StereoConfig};

/// The left and right models of a models folder: `left.cahvor[e]` and `right.cahvor[e]`, or
/// the `static-`/`online-` prefixed names `hips demo` writes (static preferred).
pub fn load_models(dir: &Path) -> Result<[CameraModel; 2]> {
    super::durable::check_model_pair(dir)?;
    let find = |side: &str| -> Result<CameraModel> {
        for prefix in ["", "static-", "online-"] {
            for ext in ["cahvore", "cahvor"] {
                let p = dir.join(format!("{prefix}{side}.{ext}"));
                if p.exists() {
                    return Ok(ModelFile::read(&p)
                        .with_context(|| format!("reading {}", p.display()))?
                        .model);
                }
            }
        }
        bail!(
            "{}: no {side}.cahvor or {side}.cahvore (nor static-/online-{side}.cahvor)",
            dir.display()
        )
    };
    Ok([find("left")?, find("right")?])
}

/// Show what is about to move and ask on the terminal, unless `yes`. A "no" (or end of
/// input) is an error that stops the command before anything moves.
pub fn confirm_motion(summary: &str, yes: bool) -> Result<()> {
    if yes {
        return Ok(());
    }
    let mut out = std::io::stderr();
    writeln!(out, "about to move the arm: {summary}")?;
    write!(out, "go ahead? [y/N] ")?;
    out.flush()?;
    let mut line = String::new();
    std::io::stdin().lock().read_line(&mut line)?;
    if matches!(line.trim(), "y" | "Y" | "yes") {
        Ok(())
    } else {
        bail!("not confirmed: nothing moved (pass --yes to skip the question)")
    }
}

/// Parse `x,y` (px).
pub fn parse_pixel(s: &str) -> Result<Vector2<f64>> {
    let v = parse_numbers(s, 2, "a pixel x,y")?;
    Ok(Vector2::new(v[0], v[1]))
}

/// Parse `lx,ly,rx,ry` (px): one pixel in each image.
pub fn parse_stereo_pixel(s: &str) -> Result<StereoPixel> {
    let v = parse_numbers(s, 4, "a stereo pixel lx,ly,rx,ry")?;
    Ok([Vector2::new(v[0], v[1]), Vector2::new(v[2], v[3])])
}

/// Parse `ax,ay,az` in mm into metres.
pub fn parse_offset_mm(s: &str) -> Result<Vector3<f64>> {
    let v = parse_numbers(s, 3, "an offset ax,ay,az (mm)")?;
    Ok(Vector3::new(v[0], v[1], v[2]) / 1000.0)
}

fn parse_numbers(s: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .with_context(|| format!("'{s}': '{x}' is not a number ({what})"))
        })
        .collect::<Result<_>>()?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("'{s}': expected {what}, {n} finite numbers");
    }
    Ok(v)
}

/// The centres of the board tags `ids` in both images, in that order (cue 0 the origin, cue 1
/// the board's x direction). Every tag must be seen once in each image.
pub fn board_cues(
    images: [&GrayImage; 2],
    ids: &[u32],
    family: AprilTagConfig,
) -> Result<Vec<StereoPixel>> {
    if ids.len() < 3 {
        bail!(
            "--board-tags: {} tags given, a target frame needs at least 3",
            ids.len()
        );
    }
    let mut detector = AprilTagTracker::new(family).context("AprilTag detector")?;
    let mut found: Vec<[Option<Vector2<f64>>; 2]> = vec![[None, None]; ids.len()];
    for (k, image) in images.iter().enumerate() {
        let dets = detector
            .detect_all(image)
            .context("detecting the board tags")?;
        for (i, id) in ids.iter().enumerate() {
            let hits: Vec<_> = dets.iter().filter(|d| d.id == Some(*id)).collect();
            match hits.as_slice() {
                [one] => found[i][k] = Some(one.center),
                [] => bail!(
                    "board tag {id} not found in the {} image",
                    ["left", "right"][k]
                ),
                _ => bail!(
                    "board tag {id} seen {} times in the {} image",
                    hits.len(),
                    ["left", "right"][k]
                ),
            }
        }
    }
    Ok(found
        .into_iter()
        .filter_map(|f| match f {
            [Some(l), Some(r)] => Some([l, r]),
            _ => None,
        })
        .collect())
}

/// A natural feature: the pixel picked in the left image, matched in the right image along its
/// epipolar curve through the current models (normalised cross-correlation).
pub fn natural_feature(
    images: [&GrayImage; 2],
    models: &[CameraModel; 2],
    left_px: Vector2<f64>,
) -> Result<(StereoPixel, f64)> {
    let m = correlate(
        images[0],
        images[1],
        &models[0],
        &models[1],
        left_px,
        &StereoConfig::default(),
    )
    .with_context(|| {
        format!(
            "matching the feature at ({:.1}, {:.1}) px in the right image",
            left_px.x, left_px.y
        )
    })?;
    Ok(([left_px, m.right_px], m.score))
}

/// Capture one pair of frames (for finding board cues or a feature).
pub fn capture_pair<C: StereoCamera>(cameras: &mut C) -> Result<[GrayImage; 2]> {
    let f = cameras
        .capture()
        .map_err(|e| anyhow::anyhow!("capturing the target images: {e}"))?;
    Ok([f.left.image, f.right.image])
}

/// Describe a target for reports.
pub fn describe(target: &Target) -> String {
    match target {
        Target::Image(q) => format!(
            "pixels ({:.1}, {:.1}) / ({:.1}, {:.1})",
            q[0].x, q[0].y, q[1].x, q[1].y
        ),
        Target::Frame { cues, offsets_m } => format!(
            "board of {} cues, offset ({:.1}, {:.1}, {:.1}) mm",
            cues.len(),
            offsets_m.x * 1e3,
            offsets_m.y * 1e3,
            offsets_m.z * 1e3
        ),
    }
}

//! `hips detect`: find fiducials in image files, print them, optionally draw them.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use hips::hardware::Detection;
use serde::Serialize;
use vision::apriltag::{AprilTagConfig, AprilTagTracker, TagFamily, TagRejection};
use vision::blob::{BlobConfig, BlobPolarity, BlobRejection, BlobTracker};
use vision::draw::draw_detections;

/// Which kind of fiducial to look for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FiducialKind {
    /// AprilTag (the C library).
    Apriltag,
    /// A round blob: dark disc on a light plate (or bright spot with --bright).
    Blob,
}

/// Find fiducials in images and print them in the project's pixel convention
/// ((0, 0) = centre of the top-left pixel).
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Fiducial kind.
    #[arg(long, value_enum, default_value = "apriltag")]
    pub fiducial: FiducialKind,
    /// AprilTag family (tag36h11, tag25h9, tag16h5, tagCircle21h7, tagCircle49h12,
    /// tagStandard41h12, tagStandard52h13, tagCustom48h12).
    #[arg(long, default_value = "tag36h11")]
    pub family: String,
    /// Only report this tag id.
    #[arg(long)]
    pub id: Option<u32>,
    /// AprilTag quad decimation (1 = full resolution, the default; 2 is faster but biases the centre by ~0.1 px).
    #[arg(long, default_value_t = 1.0)]
    pub decimate: f32,
    /// Smallest accepted AprilTag decision margin (default 30).
    #[arg(long)]
    pub min_margin: Option<f64>,
    /// Blob: look for a bright spot on a dark background instead of a dark disc.
    #[arg(long)]
    pub bright: bool,
    /// Print JSON: [{"image": PATH, "detections": [{"id", "center", "corners", "margin"}]}].
    #[arg(long)]
    pub json: bool,
    /// Write a colour PNG with the detections drawn (OUT-0.png, OUT-1.png, ... for several images).
    #[arg(long, value_name = "OUT.png")]
    pub draw: Option<PathBuf>,
    /// Image files (PNG or JPEG; colour is converted to grey; JPEGs go through the cameras'
    /// MJPEG decoder, so frames without Huffman tables work).
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
}

/// One detection in the JSON output (pixels in the project's convention).
#[derive(Debug, Serialize)]
struct JsonDetection {
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<u32>,
    center: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    corners: Option<[[f64; 2]; 4]>,
    margin: f64,
}

#[derive(Debug, Serialize)]
struct JsonImage {
    image: String,
    detections: Vec<JsonDetection>,
}

enum Tracker {
    Tag(Box<AprilTagTracker>),
    Blob(Box<BlobTracker>),
}

impl Tracker {
    fn from_args(a: &DetectArgs) -> Result<Self> {
        Ok(match a.fiducial {
            FiducialKind::Apriltag => {
                let family: TagFamily = a.family.parse()?;
                let mut cfg = AprilTagConfig {
                    family,
                    follow_id: a.id.unwrap_or(0),
                    decimation: a.decimate,
                    ..AprilTagConfig::default()
                };
                if let Some(m) = a.min_margin {
                    cfg.min_margin = m;
                }
                Tracker::Tag(Box::new(AprilTagTracker::new(cfg)?))
            }
            FiducialKind::Blob => {
                if a.id.is_some() {
                    bail!("--id applies to AprilTags only: blobs have no id");
                }
                let polarity = if a.bright {
                    BlobPolarity::Bright
                } else {
                    BlobPolarity::Dark
                };
                Tracker::Blob(Box::new(BlobTracker::new(BlobConfig {
                    polarity,
                    ..BlobConfig::default()
                })?))
            }
        })
    }

    /// Detections and a human note on what was rejected.
    fn detect(
        &mut self,
        img: &image::GrayImage,
        id: Option<u32>,
    ) -> Result<(Vec<Detection>, Vec<String>)> {
        match self {
            Tracker::Tag(t) => {
                let mut d = t.detect_all(img)?;
                if let Some(id) = id {
                    d.retain(|d| d.id == Some(id));
                }
                let notes = t
                    .last_stats()
                    .rejected
                    .iter()
                    .map(|r| match r {
                        TagRejection::LowMargin { id, margin, min } => {
                            format!("tag id {id} rejected: decision margin {margin:.1} < {min:.1} (--min-margin)")
                        }
                        TagRejection::Hamming { id, hamming, max } => {
                            format!("tag id {id} rejected: {hamming} bits corrected > {max}")
                        }
                    })
                    .collect();
                Ok((d, notes))
            }
            Tracker::Blob(t) => {
                let d = t.detect_all(img)?;
                let notes = t
                    .last_stats()
                    .rejected
                    .iter()
                    .map(|r| match r {
                        BlobRejection::TooLarge { area, max, at } => {
                            format!("region at ({:.1}, {:.1}) rejected: area {area} px > {max}", at[0], at[1])
                        }
                        BlobRejection::AtEdge { at } => {
                            format!("region at ({:.1}, {:.1}) rejected: cut by the image edge", at[0], at[1])
                        }
                        BlobRejection::NotRound { roundness, min, at } => format!(
                            "region at ({:.1}, {:.1}) rejected: roundness {roundness:.2} < {min:.2}",
                            at[0], at[1]
                        ),
                        BlobRejection::BadFill { fill, range, at } => format!(
                            "region at ({:.1}, {:.1}) rejected: fill {fill:.2} outside {:.2}..{:.2} (ring or cluster?)",
                            at[0], at[1], range.0, range.1
                        ),
                        BlobRejection::LowContrast { contrast, min, at } => format!(
                            "region at ({:.1}, {:.1}) rejected: contrast {contrast:.0} < {min:.0} grey levels",
                            at[0], at[1]
                        ),
                    })
                    .collect();
                Ok((d, notes))
            }
        }
    }
}

/// Where the drawing of image `index` of `count` goes: OUT itself for one image, else
/// OUT's stem with `-index` before the extension.
fn draw_path(out: &Path, index: usize, count: usize) -> PathBuf {
    if count == 1 {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = out
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "png".into());
    out.with_file_name(format!("{stem}-{index}.{ext}"))
}

/// Run `hips detect`.
pub fn run(args: DetectArgs) -> Result<()> {
    let mut tracker = Tracker::from_args(&args)?;
    let mut report = Vec::with_capacity(args.images.len());
    for (i, path) in args.images.iter().enumerate() {
        // The one JPEG path of hips (the cameras' MJPEG decoder): JPEGs without Huffman
        // tables, with trailing bytes, decoded to luma only.
        let img = drivers::camera::read_luma_file(path)
            .with_context(|| format!("cannot read image {}", path.display()))?;
        let (dets, notes) = tracker
            .detect(&img, args.id)
            .with_context(|| format!("detection failed in {}", path.display()))?;
        if let Some(out) = &args.draw {
            let p = draw_path(out, i, args.images.len());
            draw_detections(&img, &dets)
                .save(&p)
                .with_context(|| format!("cannot write drawing {}", p.display()))?;
        }
        if !args.json {
            println!("{}: {} detection(s)", path.display(), dets.len());
            for d in &dets {
                let id = d.id.map(|i| format!("id {i:<4} ")).unwrap_or_default();
                println!(
                    "  {id}centre ({:.3}, {:.3}) px  margin {:.1}",
                    d.center.x, d.center.y, d.margin
                );
            }
            for n in &notes {
                println!("  note: {n}");
            }
        }
        report.push(JsonImage {
            image: path.display().to_string(),
            detections: dets
                .iter()
                .map(|d| JsonDetection {
                    id: d.id,
                    center: [d.center.x, d.center.y],
                    corners: d.corners.map(|c| c.map(|p| [p.x, p.y])),
                    margin: d.margin,
                })
                .collect(),
        });
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawing_names() {
        let out = Path::new("/tmp/x/out.png");
        assert_eq!(draw_path(out, 0, 1), PathBuf::from("/tmp/x/out.png"));
        assert_eq!(draw_path(out, 2, 3), PathBuf::from("/tmp/x/out-2.png"));
        assert_eq!(
            draw_path(Path::new("pic"), 1, 2),
            PathBuf::from("pic-1.png")
        );
    }
}

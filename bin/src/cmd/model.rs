//! `hips model …`: inspect a JPL camera model file and use it from the shell.
//!
//! `info` describes a model; `project`, `unproject` and `triangulate` are filters: one
//! comma-separated record per stdin line, one per stdout line, in the same order. A record with
//! no answer (a point behind the camera, a pixel past a distortion fold, rays that do not meet)
//! prints `none`, so output line N always belongs to input line N. Blank and `#` lines are
//! copied through. Numbers are printed with full f64 precision (shortest round-trip form).

use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, Subcommand, ValueEnum};
use hips::camera::triangulate::{model_covariance, triangulate, Triangulated, TriangulationMethod};
use hips::camera::{CameraModel, ModelFile, ModelKind};
use hips::HipsError;
use nalgebra::{Vector2, Vector3};

/// Inspect and use JPL `.cahvor` / `.cahvore` camera model files.
#[derive(Debug, Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    command: ModelCommand,
}

#[derive(Debug, Subcommand)]
enum ModelCommand {
    /// Model type, vectors, internal parameters, field of view (deg) and image size.
    Info(FileArgs),
    /// World points `x,y,z` on stdin → pixels `u,v` on stdout (`none` if not visible).
    Project(FileArgs),
    /// Pixels `u,v` on stdin → rays `ox,oy,oz,dx,dy,dz` (origin, unit direction) on stdout.
    Unproject(FileArgs),
    /// Pixel pairs `uL,vL,uR,vR` on stdin → `x,y,z,cxx,cxy,cxz,cyy,cyz,czz` on stdout: the point
    /// and the 6 unique entries of its covariance (world units²) for pixel noise --sigma-px.
    Triangulate(TriangulateArgs),
    /// Write the model as an mrcal `.cameramodel` or a ROS `camera_info` YAML.
    Export(super::model_export::ExportArgs),
    /// Read an mrcal `.cameramodel` (pinhole, CAHVOR, CAHVORE) into a JPL model file.
    Import(super::model_export::ImportArgs),
}

/// World length unit of the model files.
#[derive(Debug, Args)]
struct UnitArgs {
    /// The files' world length unit in metres (0.01 for a cm model). With it, points are read
    /// and written in metres; without it, in the files' own unit.
    #[arg(long, value_name = "METRES")]
    length_unit_m: Option<f64>,
}

#[derive(Debug, Args)]
struct FileArgs {
    /// The model file (`.cahvor` / `.cahvore`).
    file: PathBuf,
    #[command(flatten)]
    unit: UnitArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Method {
    /// Reprojection-optimal (maximum likelihood under pixel noise).
    Optimal,
    /// Midpoint of the closest approach of the two rays.
    Midpoint,
}

#[derive(Debug, Args)]
struct TriangulateArgs {
    /// Left camera model file.
    left: PathBuf,
    /// Right camera model file.
    right: PathBuf,
    /// Pixel noise standard deviation (px) for the covariance.
    #[arg(long, default_value_t = 0.5, value_name = "PX")]
    sigma_px: f64,
    /// Triangulation method.
    #[arg(long, value_enum, default_value_t = Method::Optimal)]
    method: Method,
    /// Add the uncertainty of the models themselves (their files' covariance `S`) to the
    /// point covariance (optimal method only).
    #[arg(long)]
    with_model_covariance: bool,
    #[command(flatten)]
    unit: UnitArgs,
}

/// Run `hips model …`.
pub fn run(args: ModelArgs) -> anyhow::Result<()> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    match args.command {
        ModelCommand::Info(a) => info(&a, &mut out)?,
        ModelCommand::Export(a) => super::model_export::export(&a)?,
        ModelCommand::Import(a) => super::model_export::import(&a)?,
        ModelCommand::Project(a) => {
            let m = load(&a.file, &a.unit)?;
            filter(stdin.lock(), &mut out, 3, "x,y,z", |_, v| {
                match m.project(&Vector3::new(v[0], v[1], v[2])) {
                    Ok(q) => Ok(Some(join(&[q.x, q.y]))),
                    Err(HipsError::NoProjection { .. }) => Ok(None),
                    Err(e) => Err(e.into()),
                }
            })?
        }
        ModelCommand::Unproject(a) => {
            let m = load(&a.file, &a.unit)?;
            filter(stdin.lock(), &mut out, 2, "u,v", |_, v| {
                match m.unproject(&Vector2::new(v[0], v[1])) {
                    Ok(r) => {
                        let (o, d) = (r.origin, r.direction);
                        Ok(Some(join(&[o.x, o.y, o.z, d.x, d.y, d.z])))
                    }
                    Err(HipsError::NoUnprojection { .. }) => Ok(None),
                    Err(e) => Err(e.into()),
                }
            })?
        }
        ModelCommand::Triangulate(a) => {
            if !(a.sigma_px.is_finite() && a.sigma_px >= 0.0) {
                bail!(
                    "--sigma-px must be a finite number >= 0, got {}",
                    a.sigma_px
                );
            }
            let left_file = load_file(&a.left, &a.unit)?;
            let right_file = load_file(&a.right, &a.unit)?;
            let method = match a.method {
                Method::Optimal => TriangulationMethod::Optimal,
                Method::Midpoint => TriangulationMethod::Midpoint,
            };
            if a.with_model_covariance {
                if matches!(a.method, Method::Midpoint) {
                    bail!("--with-model-covariance needs --method optimal");
                }
                for (f, p) in [(&left_file, &a.left), (&right_file, &a.right)] {
                    if f.covariance.is_none() {
                        bail!(
                            "{}: no covariance S in the file (absent or all zeros), so \
                             --with-model-covariance has nothing to add",
                            p.display()
                        );
                    }
                }
            }
            let (left, right) = (&left_file.model, &right_file.model);
            filter(stdin.lock(), &mut out, 4, "uL,vL,uR,vR", |line_no, v| {
                let ql = Vector2::new(v[0], v[1]);
                let qr = Vector2::new(v[2], v[3]);
                let result = triangulate(left, right, &ql, &qr, a.sigma_px, method).and_then(|t| {
                    if !a.with_model_covariance {
                        return Ok(t);
                    }
                    let extra = model_covariance(
                        left,
                        right,
                        &t.point,
                        left_file.covariance.as_ref(),
                        right_file.covariance.as_ref(),
                    )?;
                    Ok(Triangulated {
                        covariance: t.covariance + extra,
                        ..t
                    })
                });
                match result {
                    Ok(t) => {
                        let (p, c) = (t.point, t.covariance);
                        Ok(Some(join(&[
                            p.x,
                            p.y,
                            p.z,
                            c[(0, 0)],
                            c[(0, 1)],
                            c[(0, 2)],
                            c[(1, 1)],
                            c[(1, 2)],
                            c[(2, 2)],
                        ])))
                    }
                    Err(
                        e @ (HipsError::Triangulation { .. }
                        | HipsError::NoProjection { .. }
                        | HipsError::NoUnprojection { .. }),
                    ) => {
                        tracing::warn!("stdin line {line_no}: {e}");
                        Ok(None)
                    }
                    Err(e) => Err(e.into()),
                }
            })?
        }
    }
    out.flush().context("writing stdout")?;
    Ok(())
}

/// Load a model file, converted to metres (model and covariance) when the unit is given.
fn load_file(path: &Path, unit: &UnitArgs) -> anyhow::Result<ModelFile> {
    let file = ModelFile::read(path)?;
    match unit.length_unit_m {
        Some(k) => Ok(file.scale_world(k)?),
        None => Ok(file),
    }
}

/// Load a model, converted to metres when the unit is given.
fn load(path: &Path, unit: &UnitArgs) -> anyhow::Result<CameraModel> {
    Ok(load_file(path, unit)?.model)
}

/// Numbers joined with commas, each in shortest round-trip form.
fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// Apply `f` to each record of `count` numbers read from `input`, one output line per input
/// line. `f` gets the 1-based line number and the numbers, and returns `None` for "no answer"
/// (printed as `none`).
fn filter(
    input: impl BufRead,
    out: &mut impl Write,
    count: usize,
    layout: &str,
    mut f: impl FnMut(usize, &[f64]) -> anyhow::Result<Option<String>>,
) -> anyhow::Result<()> {
    for (i, line) in input.lines().enumerate() {
        let line_no = i + 1;
        let line = line.with_context(|| format!("reading stdin line {line_no}"))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            writeln!(out, "{line}")?;
            continue;
        }
        let values = parse_record(t, count)
            .with_context(|| format!("stdin line {line_no}: expected `{layout}`, found `{t}`"))?;
        let answer = f(line_no, &values).with_context(|| format!("stdin line {line_no}"))?;
        match answer {
            Some(s) => writeln!(out, "{s}")?,
            None => writeln!(out, "none")?,
        }
    }
    Ok(())
}

/// Exactly `count` finite numbers separated by commas and/or whitespace.
fn parse_record(t: &str, count: usize) -> anyhow::Result<Vec<f64>> {
    let toks: Vec<&str> = t
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .collect();
    if toks.len() != count {
        bail!("need {count} numbers, got {}", toks.len());
    }
    toks.iter()
        .map(|s| match s.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => bail!("`{s}` is not a finite number"),
        })
        .collect()
}

fn info(a: &FileArgs, out: &mut impl Write) -> anyhow::Result<()> {
    let file = ModelFile::read(&a.file)?;
    let (m, unit) = match a.unit.length_unit_m {
        Some(k) => (
            file.model.scale_world(k)?,
            format!("m (file unit {k} m, converted)"),
        ),
        None => (
            file.model.clone(),
            "the file's own (JPL files are often cm; convert with --length-unit-m)".to_string(),
        ),
    };
    let kind = match m.kind {
        ModelKind::Cahv => "CAHV (linear pinhole)".to_string(),
        ModelKind::Cahvor => "CAHVOR (pinhole + radial distortion)".to_string(),
        ModelKind::Cahvore { linearity } => format!(
            "CAHVORE, linearity L = {linearity} ({})",
            if linearity == 1.0 {
                "perspective, JPL type 1"
            } else if linearity == 0.0 {
                "equidistant fisheye, JPL type 2"
            } else {
                "general, JPL type 3"
            }
        ),
    };
    let v3 = |v: &Vector3<f64>| format!("{} {} {}", v.x, v.y, v.z);
    writeln!(out, "file:          {}", a.file.display())?;
    writeln!(out, "model:         {kind}")?;
    match m.image_size {
        Some([w, h]) => writeln!(out, "image size:    {w} x {h} px")?,
        None => writeln!(out, "image size:    unknown (no Dimensions line)")?,
    }
    writeln!(out, "world unit:    {unit}")?;
    writeln!(out, "C:             {}", v3(&m.c))?;
    writeln!(out, "A:             {}", v3(&m.a))?;
    writeln!(out, "H (px):        {}", v3(&m.h))?;
    writeln!(out, "V (px):        {}", v3(&m.v))?;
    if !matches!(m.kind, ModelKind::Cahv) {
        writeln!(out, "O:             {}", v3(&m.o))?;
        writeln!(out, "R:             {}", v3(&m.r))?;
    }
    if matches!(m.kind, ModelKind::Cahvore { .. }) {
        writeln!(out, "E:             {}", v3(&m.e))?;
    }
    let i = m.internal();
    writeln!(out, "hs, vs (px):   {} {}   (focal lengths)", i.hs, i.vs)?;
    writeln!(out, "hc, vc (px):   {} {}   (principal point)", i.hc, i.vc)?;
    writeln!(
        out,
        "theta (deg):   {}   (angle between image axes; -90 = no skew)",
        i.theta.to_degrees()
    )?;
    if !matches!(m.kind, ModelKind::Cahv) {
        let ao = m.a.dot(&m.o).clamp(-1.0, 1.0).acos().to_degrees();
        writeln!(out, "A to O (deg):  {ao}")?;
    }
    if m.v.cross(&m.h).dot(&m.a) > 0.0 {
        writeln!(out, "warning:       (V x H)·A > 0: the image is mirrored")?;
    }
    writeln!(
        out,
        "noncentral:    {}",
        if m.is_noncentral() {
            "yes (CAHVORE with E != 0: ray origins depend on the pixel)"
        } else {
            "no"
        }
    )?;
    match field_of_view_deg(&m) {
        Some(Ok([h, v, d])) => writeln!(
            out,
            "field of view: {h:.3} deg horizontal, {v:.3} deg vertical, {d:.3} deg diagonal"
        )?,
        Some(Err(e)) => writeln!(out, "field of view: cannot be computed ({e})")?,
        None => writeln!(out, "field of view: unknown (no image size)")?,
    }
    if let Some(s) = &file.covariance {
        writeln!(out, "covariance S:  {0}x{0} (file units)", s.nrows())?;
    }
    for c in &file.comment {
        writeln!(out, "comment:       {c}")?;
    }
    Ok(())
}

/// Field of view (deg): horizontal (rays through the left and right edge midpoints), vertical
/// (top and bottom), diagonal (opposite corners). Edges are the outer pixel borders, half a
/// pixel beyond the outermost centres. Angles are measured from the axis A and added when the
/// two rays lie on opposite sides of it, so a fisheye's field beyond 180° is reported as such.
fn field_of_view_deg(m: &CameraModel) -> Option<hips::Result<[f64; 3]>> {
    let [w, h] = m.image_size?;
    let (w, h) = (f64::from(w), f64::from(h));
    let (x0, x1, y0, y1) = (-0.5, w - 0.5, -0.5, h - 0.5);
    let (xc, yc) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    let a = m.a;
    let span = |p: (f64, f64), q: (f64, f64)| -> hips::Result<f64> {
        let dp = m.unproject(&Vector2::new(p.0, p.1))?.direction;
        let dq = m.unproject(&Vector2::new(q.0, q.1))?.direction;
        let off_axis = |d: &Vector3<f64>| d.dot(&a).clamp(-1.0, 1.0).acos();
        let (tp, tq) = (off_axis(&dp), off_axis(&dq));
        let (pp, pq) = (dp - a * dp.dot(&a), dq - a * dq.dot(&a));
        let total = if pp.dot(&pq) < 0.0 {
            tp + tq
        } else {
            (tp - tq).abs()
        };
        Ok(total.to_degrees())
    };
    Some((|| {
        Ok([
            span((x0, yc), (x1, yc))?,
            span((xc, y0), (xc, y1))?,
            span((x0, y0), (x1, y1))?,
        ])
    })())
}

//! JPL `.cahvor` / `.cahvore` model files (spec `camera-models.md` §10).
//!
//! [`ModelFile`] reads the layout written by JPL's cmod (CCALADJ-compatible) and by mrcal:
//! `Model`, `Dimensions`, the vectors `C A H V O R E`, the covariance `S` (12, 18 or 21 rows),
//! the internal block `Hs/Hc/Vs/Vc/Theta` and `S internal`. `#` comments and blank lines are
//! ignored; unknown `key = value` lines are skipped with a warning (mrcal writes some).
//!
//! **Units.** A file has no unit field: C, E (and their covariance) stay in the file's world unit
//! (JPL files are often cm). [`ModelFile::read_in_metres`] or [`ModelFile::scale_world`] convert.
//! H and V are pixels, A and O unit vectors (normalised on load, spec pitfall P2), R
//! dimensionless.
//!
//! **Precision.** Numbers are written with Rust's shortest round-trip representation, so
//! write → read gives back every bit. A/O already unit to rounding are kept as read, so
//! normalising on load does not disturb that.
//!
//! **Zero covariance means unknown.** mrcal writes `S` and `S internal` as zeros; a matrix of
//! zeros reads back as `None`, and `None` is written as zeros so old parsers find the block.

mod parse;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, Matrix5};

use super::{CameraModel, ModelKind};
use crate::error::{HipsError, Result};

/// A camera model as stored in a JPL model file, with what the file carries besides it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    /// The model, in the file's world length unit.
    pub model: CameraModel,
    /// `S`: covariance of the JPL vectors (12², 18² or 21², order C, A, H, V, O, R, E; units
    /// those of the vectors, so C and E rows in the file's world unit). `None` when absent or
    /// all zeros (unknown).
    pub covariance: Option<DMatrix<f64>>,
    /// `S internal`: covariance of (hs, hc, vs, vc, θ) (px², rad²). `None` when absent or zero.
    pub internal_covariance: Option<Matrix5<f64>>,
    /// The comment lines before the first field, without the leading `#` (and one space).
    pub comment: Vec<String>,
}

impl ModelFile {
    /// A file holding only a model (no covariance, no comment).
    pub fn new(model: CameraModel) -> Self {
        Self {
            model,
            covariance: None,
            internal_covariance: None,
            comment: Vec::new(),
        }
    }

    /// Parse file text. `path` is only used to name the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        parse::parse(text, path)
    }

    /// Read a model file, keeping its world unit (C, E as written).
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| HipsError::ModelFileIo {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Read a model file whose world unit is `length_unit_m` metres (0.01 for a cm file) and
    /// convert it to metres.
    pub fn read_in_metres(path: impl AsRef<Path>, length_unit_m: f64) -> Result<Self> {
        Self::read(path)?.scale_world(length_unit_m)
    }

    /// The same file with world lengths multiplied by `factor` (C, E, and the C/E rows and
    /// columns of `S`). `factor` = 0.01 converts a cm file to metres, 100 metres to cm.
    pub fn scale_world(&self, factor: f64) -> Result<Self> {
        let model = self.model.scale_world(factor)?;
        let covariance = self.covariance.as_ref().map(|s| {
            let mut s = s.clone();
            let n = s.nrows();
            let is_length = |i: usize| i < 3 || (18..21).contains(&i);
            for i in 0..n {
                for j in 0..n {
                    if is_length(i) {
                        s[(i, j)] *= factor;
                    }
                    if is_length(j) {
                        s[(i, j)] *= factor;
                    }
                }
            }
            s
        });
        Ok(Self {
            model,
            covariance,
            internal_covariance: self.internal_covariance,
            comment: self.comment.clone(),
        })
    }

    /// Refuse what could not be read back: non-finite numbers (the reader rejects them) and a
    /// covariance whose size does not match the model.
    fn check_writable(&self) -> Result<()> {
        let m = &self.model;
        let named = [
            ("C", &m.c),
            ("A", &m.a),
            ("H", &m.h),
            ("V", &m.v),
            ("O", &m.o),
            ("R", &m.r),
            ("E", &m.e),
        ];
        for (key, v) in named {
            if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(HipsError::NotFinite {
                    what: format!("{key}[{i}] of the model to write"),
                    value: *x,
                });
            }
        }
        if let ModelKind::Cahvore { linearity } = m.kind {
            if !linearity.is_finite() {
                return Err(HipsError::NotFinite {
                    what: "linearity L of the model to write".into(),
                    value: linearity,
                });
            }
        }
        let n = m.jpl_param_count();
        if let Some(s) = &self.covariance {
            if s.shape() != (n, n) {
                return Err(HipsError::InvalidModel {
                    reason: format!(
                        "covariance S is {}x{} but the model has {n} JPL parameters",
                        s.nrows(),
                        s.ncols()
                    ),
                });
            }
        }
        let matrices = [
            (
                "S",
                self.covariance
                    .as_ref()
                    .map(|s| s.iter().copied().collect::<Vec<_>>()),
            ),
            (
                "S internal",
                self.internal_covariance
                    .map(|s| s.iter().copied().collect()),
            ),
        ];
        for (key, values) in matrices {
            if let Some(x) = values.into_iter().flatten().find(|x| !x.is_finite()) {
                return Err(HipsError::NotFinite {
                    what: format!("an entry of {key} of the model to write"),
                    value: x,
                });
            }
        }
        Ok(())
    }

    /// The file text, in the JPL layout (see the module docs), ending with a newline. Errors
    /// on non-finite values or a covariance of the wrong size.
    pub fn to_text(&self) -> Result<String> {
        self.check_writable()?;
        let m = &self.model;
        let mut out = String::new();
        for c in &self.comment {
            for line in c.lines() {
                push_line(&mut out, &format!("# {line}"));
            }
            if c.is_empty() {
                push_line(&mut out, "#");
            }
        }
        push_line(&mut out, &format!("Model = {}", model_line(m.kind)));
        if let Some([w, h]) = m.image_size {
            push_line(&mut out, &format!("Dimensions = {w} {h}"));
        }
        let vec_line = |out: &mut String, key: &str, v: &nalgebra::Vector3<f64>| {
            push_line(
                out,
                &format!("{key} = {} {} {}", num(v.x), num(v.y), num(v.z)),
            );
        };
        vec_line(&mut out, "C", &m.c);
        vec_line(&mut out, "A", &m.a);
        vec_line(&mut out, "H", &m.h);
        vec_line(&mut out, "V", &m.v);
        if !matches!(m.kind, ModelKind::Cahv) {
            vec_line(&mut out, "O", &m.o);
            vec_line(&mut out, "R", &m.r);
        }
        if matches!(m.kind, ModelKind::Cahvore { .. }) {
            vec_line(&mut out, "E", &m.e);
        }
        let n = m.jpl_param_count();
        push_line(&mut out, "S =");
        match &self.covariance {
            Some(s) => write_rows(&mut out, s),
            None => write_rows(&mut out, &DMatrix::zeros(n, n)),
        }
        let i = m.internal();
        // The four spaces after `Hs` are what old JPL parsers scan for.
        push_line(&mut out, &format!("Hs    = {}", num(i.hs)));
        push_line(&mut out, &format!("Hc    = {}", num(i.hc)));
        push_line(&mut out, &format!("Vs    = {}", num(i.vs)));
        push_line(&mut out, &format!("Vc    = {}", num(i.vc)));
        push_line(
            &mut out,
            &format!(
                "Theta = {} ({} deg)",
                num(i.theta),
                num(i.theta.to_degrees())
            ),
        );
        push_line(&mut out, "S internal =");
        let si = self.internal_covariance.unwrap_or_else(Matrix5::zeros);
        let si = DMatrix::from_iterator(5, 5, si.iter().copied());
        write_rows(&mut out, &si);
        Ok(out)
    }

    /// Write the file atomically: the text goes to a temporary file in the same folder, which
    /// is flushed to disk and then renamed over `path`, so readers never see half a model.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let text = self.to_text()?;
        let io_err = |source: std::io::Error| HipsError::ModelFileIo {
            path: path.to_path_buf(),
            source,
        };
        let name = path.file_name().ok_or_else(|| {
            io_err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the path names no file",
            ))
        })?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let tmp = dir.join(format!(
            ".{}.tmp-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        let result = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            drop(f);
            std::fs::rename(&tmp, path)
        })();
        if let Err(e) = result {
            // Best effort: do not leave the temporary file behind; the rename error is the
            // one worth reporting.
            let _ = std::fs::remove_file(&tmp);
            return Err(io_err(e));
        }
        Ok(())
    }
}

/// The text after `Model = ` for a model kind.
fn model_line(kind: ModelKind) -> String {
    match kind {
        ModelKind::Cahv => "CAHV = perspective, linear".into(),
        ModelKind::Cahvor => "CAHVOR = perspective, distortion".into(),
        ModelKind::Cahvore { linearity } => {
            if linearity == 1.0 {
                "CAHVORE1 = perspective, distortion, pupil".into()
            } else if linearity == 0.0 && linearity.is_sign_positive() {
                "CAHVORE2 = fish-eye".into()
            } else {
                format!("CAHVORE3,{} = general", num(linearity))
            }
        }
    }
}

fn push_line(out: &mut String, line: &str) {
    out.push_str(line);
    out.push('\n');
}

fn write_rows(out: &mut String, s: &DMatrix<f64>) {
    for i in 0..s.nrows() {
        for j in 0..s.ncols() {
            // Writing to a String cannot fail.
            let _ = write!(out, " {}", num(s[(i, j)]));
        }
        out.push('\n');
    }
}

/// Shortest decimal text that parses back to the same f64 (plain notation for ordinary
/// magnitudes, exponent notation for very small or large ones).
pub(crate) fn num(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-5..1e16).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

//! mrcal's `.cameramodel` files (a Python-literal dict): written for CAHVOR / CAHVORE models,
//! read for `LENSMODEL_PINHOLE`, `LENSMODEL_CAHVOR` and `LENSMODEL_CAHVORE_linearity=L`.
//!
//! mrcal stores the extrinsics as `rt_cam_ref` = (Rodrigues vector r, translation t) with
//! `p_cam = R(r)·p_ref + t`: the inverse of [`MrcalModel`]'s (`R_ref_cam`, `t_ref_cam = C`).
//! Intrinsics are in mrcal's order (spec §3.3, §4.4); C and E keep the model's world unit.
//! `imagersize` is `[columns, rows]`.
//!
//! The reader is a small parser of the literal syntax mrcal writes (dicts, lists, quoted
//! strings, numbers, `True`/`False`/`None`, `#` comments, trailing commas); an error names the
//! line and what was expected there ([`HipsError::ModelFile`]).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{CameraModel, ModelKind, MrcalModel};
use crate::error::{HipsError, Result};

/// The `lensmodel` string of a model kind (`LENSMODEL_CAHVORE_linearity=L` carries L).
pub fn lensmodel_name(kind: ModelKind) -> String {
    match kind {
        ModelKind::Cahv => "LENSMODEL_PINHOLE".into(),
        ModelKind::Cahvor => "LENSMODEL_CAHVOR".into(),
        ModelKind::Cahvore { linearity } => format!("LENSMODEL_CAHVORE_linearity={linearity:?}"),
    }
}

/// The `.cameramodel` text of a model in mrcal form, with `comment` lines first (`# ` added).
/// Numbers are written with Rust's shortest round-trip form, so the file reads back exactly.
pub fn write_cameramodel(m: &MrcalModel, image_size: [u32; 2], comment: &[String]) -> String {
    let cam_from_ref = m.ref_from_cam.transpose();
    let r = Rotation3::from_matrix_unchecked(cam_from_ref).scaled_axis();
    let t = -(cam_from_ref * m.t_ref_cam);
    let list = |v: &[f64]| {
        let mut s = String::from("[");
        for x in v {
            let _ = write!(s, " {x:?},");
        }
        s.push(']');
        s
    };
    let rt = list(&[r.x, r.y, r.z, t.x, t.y, t.z]);
    let mut out = String::new();
    for c in comment {
        let _ = writeln!(out, "# {c}");
    }
    let _ = writeln!(out, "{{");
    let _ = writeln!(out, "    'lensmodel':  '{}',", lensmodel_name(m.kind));
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,...."
    );
    let _ = writeln!(out, "    'intrinsics': {},", list(&m.intrinsics));
    let _ = writeln!(out);
    let _ = writeln!(out, "    'rt_cam_ref': {rt},");
    let _ = writeln!(
        out,
        "    'extrinsics': {rt}, # for compatibility with mrcal < 2.5"
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "    'imagersize': [ {}, {},],",
        image_size[0], image_size[1]
    );
    let _ = writeln!(out, "}}");
    out
}

/// A `.cameramodel` read back: the model (JPL form, with its image size) and its mrcal form.
#[derive(Debug, Clone, PartialEq)]
pub struct CameramodelFile {
    /// The model in mrcal form, as the file gives it.
    pub mrcal: MrcalModel,
    /// The JPL vector form of it, with `image_size` set from `imagersize`.
    pub model: CameraModel,
}

/// Parse `.cameramodel` text; `path` only names the source in errors.
pub fn read_cameramodel(text: &str, path: &Path) -> Result<CameramodelFile> {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
        line: 1,
        path,
    };
    let top = p.value()?;
    p.skip_ws();
    if p.i < p.s.len() {
        return Err(p.err("the end of the file after the closing '}'"));
    }
    let Value::Dict(entries) = top.v else {
        return Err(p.err_at(top.line, "a dict { 'lensmodel': ..., ... }"));
    };
    let end = p.line;
    let get = |key: &str| entries.iter().find(|(k, _)| k == key).map(|(_, v)| v);
    let missing = |key: &str| p.err_at(end, &format!("the field '{key}'"));
    let lens = match get("lensmodel") {
        Some(Located {
            v: Value::Str(s), ..
        }) => s.clone(),
        Some(v) => return Err(p.err_at(v.line, "'lensmodel' to be a string")),
        None => return Err(missing("lensmodel")),
    };
    let lens_line = get("lensmodel").map_or(end, |v| v.line);
    let kind = if lens == "LENSMODEL_PINHOLE" {
        ModelKind::Cahv
    } else if lens == "LENSMODEL_CAHVOR" {
        ModelKind::Cahvor
    } else if let Some(l) = lens.strip_prefix("LENSMODEL_CAHVORE_linearity=") {
        let linearity: f64 = l.trim().parse().map_err(|_| {
            p.err_at(
                lens_line,
                &format!("a number after 'linearity=' in '{lens}'"),
            )
        })?;
        ModelKind::Cahvore { linearity }
    } else {
        return Err(p.err_at(
            lens_line,
            &format!(
                "lensmodel LENSMODEL_PINHOLE, LENSMODEL_CAHVOR or LENSMODEL_CAHVORE_linearity=L \
                 (got '{lens}')"
            ),
        ));
    };
    let numbers = |key: &str, n: usize| -> Result<Vec<f64>> {
        let v = get(key).ok_or_else(|| missing(key))?;
        let Value::List(items) = &v.v else {
            return Err(p.err_at(v.line, &format!("'{key}' to be a list of {n} numbers")));
        };
        let mut out = Vec::with_capacity(items.len());
        for it in items {
            match it.v {
                Value::Num(x) if x.is_finite() => out.push(x),
                _ => {
                    return Err(p.err_at(it.line, &format!("a finite number in '{key}'")));
                }
            }
        }
        if out.len() != n {
            return Err(p.err_at(
                v.line,
                &format!(
                    "'{key}' to have {n} numbers for {lens} (it has {})",
                    out.len()
                ),
            ));
        }
        Ok(out)
    };
    let n_intr = match kind {
        ModelKind::Cahv => 4,
        ModelKind::Cahvor => 9,
        ModelKind::Cahvore { .. } => 12,
    };
    let intrinsics = numbers("intrinsics", n_intr)?;
    let rt = if get("rt_cam_ref").is_some() {
        numbers("rt_cam_ref", 6)?
    } else {
        numbers("extrinsics", 6)?
    };
    let size = numbers("imagersize", 2)?;
    let size_line = get("imagersize").map_or(end, |v| v.line);
    let to_u32 = |x: f64| {
        (x >= 1.0 && x.fract() == 0.0 && x <= f64::from(u32::MAX))
            .then_some(x as u32)
            .ok_or_else(|| p.err_at(size_line, "'imagersize' to be two positive integers"))
    };
    let (w, h) = (to_u32(size[0])?, to_u32(size[1])?);
    let r = Vector3::new(rt[0], rt[1], rt[2]);
    let t = Vector3::new(rt[3], rt[4], rt[5]);
    let cam_from_ref: Matrix3<f64> = *Rotation3::from_scaled_axis(r).matrix();
    let ref_from_cam = cam_from_ref.transpose();
    let mrcal = MrcalModel {
        kind,
        intrinsics,
        ref_from_cam,
        t_ref_cam: -(ref_from_cam * t),
    };
    let model = mrcal.to_model()?.with_image_size(w, h);
    Ok(CameramodelFile { mrcal, model })
}

#[derive(Debug, Clone, PartialEq)]
enum Value {
    Dict(Vec<(String, Located)>),
    List(Vec<Located>),
    Str(String),
    Num(f64),
    /// `True`, `False`, `None` (kept only to be skipped).
    Word,
}

#[derive(Debug, Clone, PartialEq)]
struct Located {
    v: Value,
    line: usize,
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
    line: usize,
    path: &'a Path,
}

impl Parser<'_> {
    fn err(&self, expected: &str) -> HipsError {
        self.err_at(self.line, expected)
    }

    fn err_at(&self, line: usize, expected: &str) -> HipsError {
        HipsError::ModelFile {
            path: self.path.to_path_buf(),
            line,
            expected: expected.to_string(),
        }
    }

    /// Skip blanks, newlines and `#` comments.
    fn skip_ws(&mut self) {
        while let Some(&c) = self.s.get(self.i) {
            match c {
                b'\n' => {
                    self.line += 1;
                    self.i += 1;
                }
                b' ' | b'\t' | b'\r' => self.i += 1,
                b'#' => {
                    while self.s.get(self.i).is_some_and(|&c| c != b'\n') {
                        self.i += 1;
                    }
                }
                _ => break,
            }
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.s.get(self.i).copied()
    }

    fn value(&mut self) -> Result<Located> {
        let c = self.peek().ok_or_else(|| self.err("a value"))?;
        let line = self.line;
        let v = match c {
            b'{' => {
                self.i += 1;
                let mut entries = Vec::new();
                loop {
                    if self.peek() == Some(b'}') {
                        self.i += 1;
                        break;
                    }
                    let key = self.value()?;
                    let Value::Str(k) = key.v else {
                        return Err(self.err_at(key.line, "a quoted dict key"));
                    };
                    if self.peek() != Some(b':') {
                        return Err(self.err(&format!("':' after the key '{k}'")));
                    }
                    self.i += 1;
                    let v = self.value()?;
                    entries.push((k, v));
                    match self.peek() {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {}
                        _ => return Err(self.err("',' or '}' in the dict")),
                    }
                }
                Value::Dict(entries)
            }
            b'[' | b'(' => {
                let close = if c == b'[' { b']' } else { b')' };
                self.i += 1;
                let mut items = Vec::new();
                loop {
                    if self.peek() == Some(close) {
                        self.i += 1;
                        break;
                    }
                    items.push(self.value()?);
                    match self.peek() {
                        Some(b',') => self.i += 1,
                        Some(x) if x == close => {}
                        _ => {
                            return Err(self.err(&format!("',' or '{}' in the list", close as char)))
                        }
                    }
                }
                Value::List(items)
            }
            b'\'' | b'"' => {
                self.i += 1;
                let start = self.i;
                while self.s.get(self.i).is_some_and(|&x| x != c && x != b'\n') {
                    self.i += 1;
                }
                if self.s.get(self.i) != Some(&c) {
                    return Err(self.err_at(line, "a closing quote on the same line"));
                }
                let text = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
                self.i += 1;
                Value::Str(text)
            }
            _ => {
                let start = self.i;
                while self
                    .s
                    .get(self.i)
                    .is_some_and(|&x| x.is_ascii_alphanumeric() || b"+-._".contains(&x))
                {
                    self.i += 1;
                }
                let word = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
                if word.is_empty() {
                    return Err(self.err(&format!(
                        "a value (number, string, list or dict), found '{}'",
                        c as char
                    )));
                }
                if matches!(word.as_str(), "True" | "False" | "None") {
                    Value::Word
                } else {
                    Value::Num(
                        word.parse()
                            .map_err(|_| self.err(&format!("a number, found '{word}'")))?,
                    )
                }
            }
        };
        Ok(Located { v, line })
    }
}

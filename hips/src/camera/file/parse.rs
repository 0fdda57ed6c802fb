//! The reader of [`ModelFile`]: line by line, every failure naming file, line and expectation.

use std::path::Path;

use nalgebra::{DMatrix, Matrix5, Vector3};

use super::{internal_of, ModelFile};
use crate::camera::{CameraModel, ModelKind};
use crate::error::{HipsError, Result};

/// A value and the 1-based line it came from.
struct Field<T> {
    value: T,
    line: usize,
}

/// Rows of a matrix block, each with its line.
type Rows = Vec<(usize, Vec<f64>)>;

/// Vector keys in JPL order.
const VECTOR_KEYS: [&str; 7] = ["C", "A", "H", "V", "O", "R", "E"];
/// Internal-block keys.
const INTERNAL_KEYS: [&str; 5] = ["Hs", "Hc", "Vs", "Vc", "Theta"];

/// Everything found in the file, before it is checked for consistency.
#[derive(Default)]
struct Raw {
    model: Option<Field<ModelKind>>,
    dims: Option<Field<[u32; 2]>>,
    vectors: [Option<Field<Vector3<f64>>>; 7],
    internal: [Option<Field<f64>>; 5],
    s: Option<Field<Rows>>,
    s_internal: Option<Field<Rows>>,
    comment: Vec<String>,
}

/// Errors of one file.
struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, line: usize, expected: impl Into<String>) -> HipsError {
        HipsError::ModelFile {
            path: self.path.to_path_buf(),
            line,
            expected: expected.into(),
        }
    }

    fn set<T>(&self, slot: &mut Option<Field<T>>, value: T, line: usize, key: &str) -> Result<()> {
        if let Some(first) = slot {
            return Err(self.err(
                line,
                format!("only one `{key} =` line (the first is line {})", first.line),
            ));
        }
        *slot = Some(Field { value, line });
        Ok(())
    }
}

/// Parse the text of a `.cahvor` / `.cahvore` file.
pub(super) fn parse(text: &str, path: &Path) -> Result<ModelFile> {
    let ctx = Ctx { path };
    let lines: Vec<&str> = text.lines().collect();
    let mut raw = Raw::default();
    let mut seen_field = false;
    let mut in_unknown = false;
    let mut i = 0;
    while i < lines.len() {
        let line = i + 1;
        let t = lines[i].trim();
        i += 1;
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            if !seen_field {
                raw.comment
                    .push(c.strip_prefix(' ').unwrap_or(c).to_string());
            }
            continue;
        }
        let Some((key, value)) = t.split_once('=') else {
            if in_unknown {
                continue;
            }
            return Err(ctx.err(line, format!("a `KEY = value` line, found `{t}`")));
        };
        seen_field = true;
        in_unknown = false;
        let key = key.trim();
        let value = value.trim();
        if let Some(k) = VECTOR_KEYS.iter().position(|&v| v == key) {
            let v = vector(&ctx, value, line, key)?;
            ctx.set(&mut raw.vectors[k], v, line, key)?;
        } else if let Some(k) = INTERNAL_KEYS.iter().position(|&v| v == key) {
            let x = internal_value(&ctx, value, line, key)?;
            ctx.set(&mut raw.internal[k], x, line, key)?;
        } else {
            match key {
                "Model" => {
                    let kind = model_kind(value).map_err(|e| ctx.err(line, e))?;
                    ctx.set(&mut raw.model, kind, line, key)?;
                }
                "Dimensions" => {
                    let d = dimensions(value).map_err(|e| ctx.err(line, e))?;
                    ctx.set(&mut raw.dims, d, line, key)?;
                }
                "S" | "S internal" => {
                    let rows = matrix_rows(&ctx, &lines, &mut i, value, line, key)?;
                    let slot = if key == "S" {
                        &mut raw.s
                    } else {
                        &mut raw.s_internal
                    };
                    ctx.set(slot, rows, line, key)?;
                }
                _ => {
                    tracing::warn!("{}:{line}: ignoring unknown field `{key}`", path.display());
                    in_unknown = true;
                }
            }
        }
    }
    assemble(&ctx, raw, lines.len() + 1)
}

/// Check the fields against each other and build the model.
fn assemble(ctx: &Ctx, raw: Raw, end_line: usize) -> Result<ModelFile> {
    let [c, a, h, v, o, r, e] = &raw.vectors;
    let kind = match &raw.model {
        Some(m) => m.value,
        None if e.is_some() => {
            return Err(ctx.err(
                end_line,
                "a `Model = CAHVORE<type>` line (the file has an E vector)",
            ))
        }
        None if r.is_some() => ModelKind::Cahvor,
        None => ModelKind::Cahv,
    };
    let kind_name = match kind {
        ModelKind::Cahv => "CAHV",
        ModelKind::Cahvor => "CAHVOR",
        ModelKind::Cahvore { .. } => "CAHVORE",
    };
    let required = |f: &Option<Field<Vector3<f64>>>, key: &str| -> Result<(Vector3<f64>, usize)> {
        f.as_ref().map(|f| (f.value, f.line)).ok_or_else(|| {
            ctx.err(
                end_line,
                format!("a line `{key} = x y z` (required for a {kind_name} model; missing)"),
            )
        })
    };
    let forbidden = |f: &Option<Field<Vector3<f64>>>, key: &str| -> Result<()> {
        match f {
            Some(f) => Err(ctx.err(
                f.line,
                format!("no `{key} =` line in a {kind_name} model (see the Model line)"),
            )),
            None => Ok(()),
        }
    };
    let (c, _) = required(c, "C")?;
    let (a_raw, a_line) = required(a, "A")?;
    let (h, _) = required(h, "H")?;
    let (v, _) = required(v, "V")?;
    let a = unit_from_file(ctx, a_raw, a_line, "A")?;
    let (o, r, e) = match kind {
        ModelKind::Cahv => {
            forbidden(o, "O")?;
            forbidden(r, "R")?;
            forbidden(e, "E")?;
            (a, Vector3::zeros(), Vector3::zeros())
        }
        ModelKind::Cahvor | ModelKind::Cahvore { .. } => {
            let (o_raw, o_line) = required(o, "O")?;
            let (r, _) = required(r, "R")?;
            let e = if matches!(kind, ModelKind::Cahvore { .. }) {
                required(e, "E")?.0
            } else {
                forbidden(e, "E")?;
                Vector3::zeros()
            };
            (unit_from_file(ctx, o_raw, o_line, "O")?, r, e)
        }
    };
    let model = CameraModel {
        kind,
        c,
        a,
        h,
        v,
        o,
        r,
        e,
        image_size: raw.dims.as_ref().map(|d| d.value),
    };
    warn_internal_mismatch(ctx, &model, &raw.internal);
    let n = model.jpl_param_count();
    let covariance = match &raw.s {
        Some(f) => square(ctx, &f.value, f.line, n, "S", kind_name)?,
        None => None,
    };
    let internal_covariance = match &raw.s_internal {
        Some(f) => square(ctx, &f.value, f.line, 5, "S internal", "any")?
            .map(|m| Matrix5::from_iterator(m.iter().copied())),
        None => None,
    };
    Ok(ModelFile {
        model,
        covariance,
        internal_covariance,
        comment: raw.comment,
    })
}

/// A and O must be unit (spec P2). A vector already unit to rounding is kept bit for bit (so
/// write → read is exact); otherwise it is divided by its length.
fn unit_from_file(ctx: &Ctx, v: Vector3<f64>, line: usize, key: &str) -> Result<Vector3<f64>> {
    let n2 = v.norm_squared();
    if n2 < 1e-24 {
        return Err(ctx.err(line, format!("a nonzero {key} vector")));
    }
    if (n2 - 1.0).abs() <= 8.0 * f64::EPSILON {
        Ok(v)
    } else {
        Ok(v / n2.sqrt())
    }
}

/// The internal block is derived data: when it disagrees with C, A, H, V the vectors win, and
/// the disagreement is logged.
fn warn_internal_mismatch(ctx: &Ctx, model: &CameraModel, internal: &[Option<Field<f64>>; 5]) {
    let i = internal_of(model);
    let computed = [i.hs, i.hc, i.vs, i.vc, i.theta];
    for (k, f) in internal.iter().enumerate() {
        if let Some(f) = f {
            let tol = 1e-4 * computed[k].abs().max(1.0);
            if (f.value - computed[k]).abs() > tol {
                tracing::warn!(
                    "{}:{}: {} = {} in the file but {} from C, A, H, V; using the vectors",
                    ctx.path.display(),
                    f.line,
                    INTERNAL_KEYS[k],
                    f.value,
                    computed[k]
                );
            }
        }
    }
}

/// Check an n×n block; all zeros (mrcal's "unknown") gives `None`.
fn square(
    ctx: &Ctx,
    rows: &Rows,
    line: usize,
    n: usize,
    key: &str,
    kind_name: &str,
) -> Result<Option<DMatrix<f64>>> {
    if rows.len() != n {
        let at = rows.get(n).map(|r| r.0).unwrap_or(line);
        return Err(ctx.err(
            at,
            format!(
                "{n} rows of {n} numbers after `{key} =` for a {kind_name} model, found {} rows",
                rows.len()
            ),
        ));
    }
    let mut m = DMatrix::zeros(n, n);
    for (i, (row_line, row)) in rows.iter().enumerate() {
        if row.len() != n {
            return Err(ctx.err(
                *row_line,
                format!(
                    "{n} numbers in row {} of `{key}`, found {}",
                    i + 1,
                    row.len()
                ),
            ));
        }
        for (j, x) in row.iter().enumerate() {
            m[(i, j)] = *x;
        }
    }
    Ok(if m.iter().all(|x| *x == 0.0) {
        None
    } else {
        Some(m)
    })
}

/// Read the rows of a matrix block: numbers after `S =` on its own line, then every following
/// line up to the next `key = value` line (blank and comment lines skipped).
fn matrix_rows(
    ctx: &Ctx,
    lines: &[&str],
    i: &mut usize,
    first: &str,
    line: usize,
    key: &str,
) -> Result<Rows> {
    let mut rows = Vec::new();
    if !first.is_empty() {
        rows.push((line, numbers(ctx, first, line, key, 1)?));
    }
    while *i < lines.len() {
        let t = lines[*i].trim();
        if t.contains('=') {
            break;
        }
        *i += 1;
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let row = numbers(ctx, t, *i, key, rows.len() + 1)?;
        rows.push((*i, row));
    }
    Ok(rows)
}

fn numbers(ctx: &Ctx, text: &str, line: usize, key: &str, row: usize) -> Result<Vec<f64>> {
    text.split_whitespace()
        .map(|tok| {
            finite(tok).ok_or_else(|| {
                ctx.err(
                    line,
                    format!("a finite number in row {row} of `{key}`, found `{tok}`"),
                )
            })
        })
        .collect()
}

/// A finite f64, or `None` (Rust's parser would accept `NaN` and `inf`; files may not).
fn finite(tok: &str) -> Option<f64> {
    tok.parse::<f64>().ok().filter(|x| x.is_finite())
}

fn vector(ctx: &Ctx, value: &str, line: usize, key: &str) -> Result<Vector3<f64>> {
    let toks: Vec<&str> = value.split_whitespace().collect();
    if toks.len() != 3 {
        return Err(ctx.err(
            line,
            format!("3 numbers after `{key} =`, found {}", toks.len()),
        ));
    }
    let mut v = Vector3::zeros();
    for (k, tok) in toks.iter().enumerate() {
        v[k] = finite(tok).ok_or_else(|| {
            ctx.err(
                line,
                format!("a finite number for {key}[{k}], found `{tok}`"),
            )
        })?;
    }
    Ok(v)
}

/// `Hs = 340.78`, …; `Theta = -1.5708 (-90.0 deg)` (the part in brackets is a comment).
fn internal_value(ctx: &Ctx, value: &str, line: usize, key: &str) -> Result<f64> {
    let mut toks = value.split_whitespace();
    let first = toks.next().unwrap_or("");
    let x = finite(first).ok_or_else(|| {
        ctx.err(
            line,
            format!("a finite number after `{key} =`, found `{first}`"),
        )
    })?;
    let rest: Vec<&str> = toks.collect();
    let theta_comment = key == "Theta" && rest.first().is_some_and(|r| r.starts_with('('));
    if !rest.is_empty() && !theta_comment {
        return Err(ctx.err(
            line,
            format!(
                "one number after `{key} =`, found also `{}`",
                rest.join(" ")
            ),
        ));
    }
    Ok(x)
}

fn dimensions(value: &str) -> std::result::Result<[u32; 2], String> {
    let toks: Vec<&str> = value.split_whitespace().collect();
    let bad = || {
        format!("two positive whole numbers (columns rows) after `Dimensions =`, found `{value}`")
    };
    if toks.len() != 2 {
        return Err(bad());
    }
    let w: u32 = toks[0].parse().map_err(|_| bad())?;
    let h: u32 = toks[1].parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok([w, h])
}

/// The model type after `Model =`: `CAHV`, `CAHVOR`, `CAHVORE1`, `CAHVORE2`, `CAHVORE3,<L>`,
/// optionally followed by `= description`.
fn model_kind(value: &str) -> std::result::Result<ModelKind, String> {
    let name = value.split('=').next().unwrap_or("").trim();
    let upper = name.to_ascii_uppercase();
    let bad = || {
        format!(
            "a model type `CAHV`, `CAHVOR`, `CAHVORE1`, `CAHVORE2` or `CAHVORE3,<L>`, found `{name}`"
        )
    };
    match upper.as_str() {
        "CAHV" => return Ok(ModelKind::Cahv),
        "CAHVOR" => return Ok(ModelKind::Cahvor),
        _ => {}
    }
    let Some(rest) = upper.strip_prefix("CAHVORE") else {
        return Err(bad());
    };
    let rest = rest.trim_start();
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    let after = rest[digits.len()..].trim();
    let param = match after.strip_prefix(',') {
        Some(p) => {
            let p = p.trim();
            Some(finite(p).ok_or_else(|| {
                format!("a finite linearity L after `CAHVORE{digits},`, found `{p}`")
            })?)
        }
        None if after.is_empty() => None,
        None => return Err(bad()),
    };
    let linearity = match (digits.as_str(), param) {
        // JPL: type 1 is L = 1 and type 2 is L = 0 whatever the parameter says (spec §4.4).
        ("1", _) => 1.0,
        ("2", _) => 0.0,
        ("3", Some(l)) => l,
        ("3", None) => {
            return Err(format!(
                "`CAHVORE3,<L>` (type 3 needs the linearity L), found `{name}`"
            ))
        }
        _ => return Err(bad()),
    };
    Ok(ModelKind::Cahvore { linearity })
}

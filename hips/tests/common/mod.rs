//! Shared helpers of the `hips` camera tests: where the shared vectors live, JSON accessors,
//! and the models of `camera-models.json`.
#![allow(dead_code)]

use std::path::PathBuf;

use hips::camera::CameraModel;
use nalgebra::{DMatrix, Vector2, Vector3};
use serde_json::Value;

/// The shared read-only folder: `$HIPS_SHARED_DIR` if set, else `<manifest>/../../shared`
/// (the shared folder beside the repository clone), else `/work/shared`.
pub fn shared_dir() -> PathBuf {
    if let Ok(d) = std::env::var("HIPS_SHARED_DIR") {
        return PathBuf::from(d);
    }
    let beside = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    if beside.join("vectors").is_dir() {
        return beside;
    }
    PathBuf::from("/work/shared")
}

/// `vectors/camera-models.json`, parsed.
pub fn vectors() -> Value {
    let path = shared_dir().join("vectors/camera-models.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub fn v3(v: &Value) -> Vector3<f64> {
    Vector3::new(f(&v[0]), f(&v[1]), f(&v[2]))
}

pub fn v2(v: &Value) -> Vector2<f64> {
    Vector2::new(f(&v[0]), f(&v[1]))
}

/// A JSON array of rows as a matrix.
pub fn mat(v: &Value) -> DMatrix<f64> {
    let rows = v.as_array().unwrap();
    let nc = rows[0].as_array().unwrap().len();
    DMatrix::from_fn(rows.len(), nc, |i, j| f(&rows[i][j]))
}

/// The model of a camera record's `jpl` block.
pub fn model_of(cam: &Value) -> CameraModel {
    let j = &cam["jpl"];
    let (c, a, h, v, o, r) = (
        v3(&j["C"]),
        v3(&j["A"]),
        v3(&j["H"]),
        v3(&j["V"]),
        v3(&j["O"]),
        v3(&j["R"]),
    );
    if j.get("E").is_some() {
        CameraModel::cahvore(c, a, h, v, o, r, v3(&j["E"]), f(&j["linearity"])).unwrap()
    } else {
        CameraModel::cahvor(c, a, h, v, o, r).unwrap()
    }
}

pub fn camera<'a>(all: &'a Value, name: &str) -> &'a Value {
    all["cameras"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no camera {name}"))
}

/// max |a − b| over all entries.
pub fn max_abs_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).abs().max()
}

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

/// A random, plausible camera model: general pose, fx, fy in 300–1200 px, small skew, O
/// within ~3° of A, moderate distortion, E of a few mm for CAHVORE. `kind`: 0 CAHV,
/// 1 CAHVOR, 2 CAHVORE L = 1, 3 CAHVORE L = 0, 4 CAHVORE general L in [−0.5, 1].
pub fn random_model<R: rand::Rng>(rng: &mut R, kind: u32) -> CameraModel {
    use hips::camera::Pinhole;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    let axis = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let rot = UnitQuaternion::from_scaled_axis(axis * rng.gen_range(0.0..3.0));
    let c = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let t = -(rot * c);
    let pin = Pinhole {
        fx: rng.gen_range(300.0..1200.0),
        fy: rng.gen_range(300.0..1200.0),
        cx: rng.gen_range(200.0..800.0),
        cy: rng.gen_range(150.0..600.0),
        skew: rng.gen_range(-3.0..3.0),
        camera_from_world: Isometry3::from_parts(Translation3::from(t), rot),
    };
    let cahv = pin.to_cahv().unwrap();
    if kind == 0 {
        return cahv;
    }
    let (alpha, beta) = (rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05));
    let o_cam = Vector3::new(
        f64::sin(alpha) * f64::cos(beta),
        f64::sin(beta),
        f64::cos(alpha) * f64::cos(beta),
    );
    let o = rot.inverse() * o_cam;
    let r = Vector3::new(
        rng.gen_range(-0.05..0.05),
        rng.gen_range(-0.2..0.1),
        rng.gen_range(-0.01..0.05),
    );
    if kind == 1 {
        return CameraModel::cahvor(cahv.c, cahv.a, cahv.h, cahv.v, o, r).unwrap();
    }
    let e = Vector3::new(
        rng.gen_range(-0.005..0.005),
        rng.gen_range(-0.003..0.003),
        rng.gen_range(-0.001..0.001),
    );
    let l = match kind {
        2 => 1.0,
        3 => 0.0,
        _ => rng.gen_range(-0.5..1.0),
    };
    CameraModel::cahvore(cahv.c, cahv.a, cahv.h, cahv.v, o, r, e, l).unwrap()
}

/// A random world point at `range` (world units) and at most `max_angle` (rad) off the
/// model's O axis (A for CAHV).
pub fn random_point<R: rand::Rng>(
    rng: &mut R,
    m: &CameraModel,
    max_angle: f64,
    range: f64,
) -> Vector3<f64> {
    let o = m.o;
    let u = o.cross(&Vector3::new(0.3, -0.5, 0.8)).normalize();
    let w = o.cross(&u);
    let ang = max_angle * rng.gen_range(0.0f64..1.0).sqrt();
    let az = rng.gen_range(0.0..std::f64::consts::TAU);
    let dir = ang.cos() * o + ang.sin() * (az.cos() * u + az.sin() * w);
    m.c + range * dir
}

//! Helpers shared by the `hips` integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared read-only folder (spec, vectors): `$HIPS_SHARED_DIR` if set, else
/// `<CARGO_MANIFEST_DIR>/../../shared`, else `/work/shared`.
pub fn shared_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("HIPS_SHARED_DIR") {
        return PathBuf::from(d);
    }
    let beside = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    if beside.is_dir() {
        return beside;
    }
    PathBuf::from("/work/shared")
}

/// The parsed `vectors/camera-models.json`.
pub fn camera_vectors() -> serde_json::Value {
    let path = shared_dir().join("vectors/camera-models.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of 3 numbers as a vector.
pub fn vec3(v: &serde_json::Value) -> nalgebra::Vector3<f64> {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), 3, "{v}");
    nalgebra::Vector3::new(
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    )
}

/// A JSON array of 2 numbers as a vector.
pub fn vec2(v: &serde_json::Value) -> nalgebra::Vector2<f64> {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), 2, "{v}");
    nalgebra::Vector2::new(a[0].as_f64().unwrap(), a[1].as_f64().unwrap())
}

/// A JSON 3×3 array as a matrix.
pub fn mat3(v: &serde_json::Value) -> nalgebra::Matrix3<f64> {
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let mut m = nalgebra::Matrix3::zeros();
    for (i, r) in rows.iter().enumerate() {
        let r = vec3(r);
        for j in 0..3 {
            m[(i, j)] = r[j];
        }
    }
    m
}

/// A fresh empty folder under the system temp dir, unique to this process and `tag`.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hips-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

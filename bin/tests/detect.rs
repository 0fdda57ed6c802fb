//! `hips detect` end to end on generated PNGs.

use std::path::PathBuf;
use std::process::Command;

use image::{GrayImage, Luma};
use vision::apriltag::TagFamily;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hips-detect-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// tag36h11 id 5, 8 px per cell, bitmap top-left pixel at (100, 60): the tag centre is at
/// (100 + 40 − 0.5, 60 + 40 − 0.5) in the project's pixels.
fn tag_png(path: &PathBuf) {
    let bm = TagFamily::Tag36h11.bitmap(5).unwrap();
    let mut img = GrayImage::from_pixel(320, 240, Luma([150]));
    for y in 0..80 {
        for x in 0..80 {
            let v = if bm.get_pixel(x / 8, y / 8).0[0] < 128 {
                30
            } else {
                220
            };
            img.put_pixel(100 + x, 60 + y, Luma([v]));
        }
    }
    img.save(path).unwrap();
}

fn disc_png(path: &PathBuf) {
    let img = GrayImage::from_fn(160, 120, |x, y| {
        let (dx, dy) = (x as f64 - 70.0, y as f64 - 50.0);
        Luma([if dx * dx + dy * dy <= 36.0 { 40 } else { 200 }])
    });
    img.save(path).unwrap();
}

fn hips(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hips"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn json_and_drawings_for_tags() {
    let d = scratch("tag");
    let a = d.join("a.png");
    let b = d.join("b.png");
    tag_png(&a);
    GrayImage::from_pixel(64, 48, Luma([128])).save(&b).unwrap();
    let draw = d.join("out.png");
    let (ok, stdout, stderr) = hips(&[
        "detect",
        "--json",
        "--draw",
        draw.to_str().unwrap(),
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let arr = v.as_array().unwrap();
    assert_eq!(arr.len(), 2);
    assert_eq!(arr[0]["image"], a.to_str().unwrap());
    let dets = arr[0]["detections"].as_array().unwrap();
    assert_eq!(dets.len(), 1);
    assert_eq!(dets[0]["id"], 5);
    let c = &dets[0]["center"];
    let (u, v) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
    assert!(
        (u - 139.5).abs() < 0.25 && (v - 99.5).abs() < 0.25,
        "centre ({u}, {v})"
    );
    assert_eq!(dets[0]["corners"].as_array().unwrap().len(), 4);
    assert!(dets[0]["margin"].as_f64().unwrap() > 30.0);
    assert!(arr[1]["detections"].as_array().unwrap().is_empty());
    let drawn = image::open(d.join("out-0.png")).unwrap().to_rgb8();
    assert_eq!(drawn.dimensions(), (320, 240));
    assert_eq!(drawn.get_pixel(139, 99).0, [255, 0, 0]);
    assert!(d.join("out-1.png").exists());

    // Filtering by another id finds nothing; the human output says so.
    let (ok, stdout, _) = hips(&["detect", "--id", "6", a.to_str().unwrap()]);
    assert!(ok);
    assert!(stdout.contains("0 detection(s)"), "{stdout}");
}

#[test]
fn blobs_have_no_corners_and_errors_name_the_file() {
    let d = scratch("blob");
    let p = d.join("disc.png");
    disc_png(&p);
    let (ok, stdout, stderr) = hips(&[
        "detect",
        "--fiducial",
        "blob",
        "--json",
        p.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let det = &v[0]["detections"][0];
    assert!(det.get("corners").is_none());
    assert!((det["center"][0].as_f64().unwrap() - 70.0).abs() < 0.05);
    assert!((det["center"][1].as_f64().unwrap() - 50.0).abs() < 0.05);

    let missing = d.join("nope.png");
    let (ok, _, stderr) = hips(&["detect", missing.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("nope.png"), "{stderr}");
    let (ok, _, stderr) = hips(&["detect", "--family", "tag99h1", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("tag36h11"), "{stderr}");
}

/// The JPEG with its DHT segments cut out and zero padding after EOI, as many UVC cameras
/// send their MJPEG frames.
fn as_camera_mjpeg(jpeg: &[u8]) -> Vec<u8> {
    let mut out = vec![0xFF, 0xD8];
    let mut pos = 2;
    while jpeg[pos + 1] != 0xDA {
        let len = usize::from(u16::from_be_bytes([jpeg[pos + 2], jpeg[pos + 3]]));
        if jpeg[pos + 1] != 0xC4 {
            out.extend_from_slice(&jpeg[pos..pos + 2 + len]);
        }
        pos += 2 + len;
    }
    out.extend_from_slice(&jpeg[pos..]);
    out.extend_from_slice(&[0; 256]);
    out
}

#[test]
fn a_camera_frame_without_huffman_tables_is_detected() {
    let d = scratch("mjpeg");
    let png = d.join("tag.png");
    tag_png(&png);
    let img = image::open(&png).unwrap().to_luma8();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .encode(img.as_raw(), 320, 240, image::ExtendedColorType::L8)
        .unwrap();
    let frame = d.join("frame.jpg");
    std::fs::write(&frame, as_camera_mjpeg(&jpeg)).unwrap();
    let (ok, stdout, stderr) = hips(&["detect", "--json", frame.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let dets = v[0]["detections"].as_array().unwrap();
    assert_eq!(dets.len(), 1, "{stdout}");
    let c = &dets[0]["center"];
    let (u, v) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
    assert!(
        (u - 139.5).abs() < 0.5 && (v - 99.5).abs() < 0.5,
        "({u}, {v})"
    );
}

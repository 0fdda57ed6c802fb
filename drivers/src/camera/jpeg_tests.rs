//! Tests of the JPEG path on frames made without Huffman tables: a JPEG encoded by `image`
//! (which writes the standard tables) with its DHT segments cut out, as a UVC camera sends it.

use std::collections::BTreeMap;

use image::codecs::jpeg::JpegEncoder;
use image::{ExtendedColorType, GrayImage, Luma, RgbImage};

use super::*;

fn textured_rgb(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let v = ((x * 7 + y * 13) % 256) as u8;
        image::Rgb([v, v.wrapping_mul(3), 255 - v])
    })
}

fn encode_rgb(img: &RgbImage, quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, quality)
        .encode(
            img.as_raw(),
            img.width(),
            img.height(),
            ExtendedColorType::Rgb8,
        )
        .unwrap();
    out
}

fn encode_grey(img: &GrayImage) -> Vec<u8> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, 90)
        .encode(
            img.as_raw(),
            img.width(),
            img.height(),
            ExtendedColorType::L8,
        )
        .unwrap();
    out
}

/// The header segments before the first SOS: (marker, whole segment bytes), and the offset of SOS.
fn header_segments(jpeg: &[u8]) -> (Vec<(u8, Vec<u8>)>, usize) {
    let mut segs = Vec::new();
    let mut pos = 2;
    loop {
        assert_eq!(jpeg[pos], 0xFF, "marker expected at {pos}");
        let marker = jpeg[pos + 1];
        if marker == 0xDA {
            return (segs, pos);
        }
        let len = usize::from(u16::from_be_bytes([jpeg[pos + 2], jpeg[pos + 3]]));
        segs.push((marker, jpeg[pos..pos + 2 + len].to_vec()));
        pos += 2 + len;
    }
}

/// The JPEG with every DHT segment removed (what a table-less UVC camera sends).
fn strip_dht(jpeg: &[u8]) -> Vec<u8> {
    let (segs, sos) = header_segments(jpeg);
    let mut out = vec![0xFF, 0xD8];
    let mut removed = 0;
    for (m, bytes) in segs {
        if m == 0xC4 {
            removed += 1;
        } else {
            out.extend_from_slice(&bytes);
        }
    }
    assert!(removed > 0, "the encoder wrote no DHT to strip");
    out.extend_from_slice(&jpeg[sos..]);
    out
}

/// Huffman tables of DHT segments: (class << 4 | id) → (bits, values).
fn tables_of(segments: &[Vec<u8>]) -> BTreeMap<u8, (Vec<u8>, Vec<u8>)> {
    let mut t = BTreeMap::new();
    for seg in segments {
        let mut p = 4;
        while p < seg.len() {
            let tc_th = seg[p];
            let bits = seg[p + 1..p + 17].to_vec();
            let n: usize = bits.iter().map(|&b| usize::from(b)).sum();
            let values = seg[p + 17..p + 17 + n].to_vec();
            t.insert(tc_th, (bits, values));
            p += 17 + n;
        }
    }
    t
}

#[test]
fn the_standard_tables_are_those_an_encoder_writes() {
    let jpeg = encode_rgb(&textured_rgb(32, 16), 80);
    let (segs, _) = header_segments(&jpeg);
    let dht: Vec<Vec<u8>> = segs
        .into_iter()
        .filter(|(m, _)| *m == 0xC4)
        .map(|(_, b)| b)
        .collect();
    let encoder = tables_of(&dht);
    let ours = tables_of(&[standard_huffman_segment()]);
    assert_eq!(ours.len(), 4);
    assert_eq!(encoder, ours, "the K.3 tables differ from the encoder's");
    // Code counts add up to the symbol counts (12 DC categories, 162 AC run/sizes).
    for (k, (bits, values)) in &ours {
        let n: usize = bits.iter().map(|&b| usize::from(b)).sum();
        assert_eq!(n, values.len(), "table {k:#04x}");
    }
}

#[test]
fn colour_frames_without_huffman_tables_decode_like_the_original() {
    let jpeg = encode_rgb(&textured_rgb(64, 48), 85);
    let bare = strip_dht(&jpeg);
    assert!(!bare.windows(2).any(|w| w == [0xFF, 0xC4]));
    // Without tables the decoder alone refuses the frame (the bug of the issue).
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::Luma);
    assert!(JpegDecoder::new_with_options(bare.as_slice(), options)
        .decode()
        .is_err());
    let with_tables = decode_jpeg_luma(&jpeg).unwrap();
    let without = decode_jpeg_luma(&bare).unwrap();
    assert_eq!(without.dimensions(), (64, 48));
    assert_eq!(without, with_tables);
}

#[test]
fn grey_frames_without_huffman_tables_decode_like_the_original() {
    let img = GrayImage::from_fn(40, 24, |x, y| Luma([((x * 5 + y * 11) % 256) as u8]));
    let jpeg = encode_grey(&img);
    let got = decode_jpeg_luma(&strip_dht(&jpeg)).unwrap();
    assert_eq!(got, decode_jpeg_luma(&jpeg).unwrap());
    let err = got
        .pixels()
        .zip(img.pixels())
        .map(|(a, b)| (i32::from(a.0[0]) - i32::from(b.0[0])).abs())
        .max()
        .unwrap();
    assert!(err <= 16, "round trip error {err}");
}

#[test]
fn luma_only_is_the_jpeg_luma_of_the_source() {
    // A smooth colour scene: the decoded Y is the source's BT.601 luma (what the encoder
    // stored) up to the JPEG error. (`image`'s RGB → luma uses Rec. 709 weights, so the former
    // path differs from it on saturated colours; for grey scenes both agree.)
    let src = RgbImage::from_fn(64, 48, |x, y| {
        image::Rgb([(60 + 2 * x) as u8, (80 + 3 * y) as u8, (200 - x - y) as u8])
    });
    let ours = decode_jpeg_luma(&encode_rgb(&src, 95)).unwrap();
    let mut worst = 0.0f64;
    let mut sum = 0.0;
    for (p, q) in src.pixels().zip(ours.pixels()) {
        let [r, g, b] = p.0.map(f64::from);
        let y = 0.299 * r + 0.587 * g + 0.114 * b;
        let d = (y - f64::from(q.0[0])).abs();
        worst = worst.max(d);
        sum += d;
    }
    let mean = sum / f64::from(64 * 48);
    assert!(
        worst <= 4.0 && mean <= 1.0,
        "luma error max {worst}, mean {mean}"
    );
}

#[test]
fn padding_and_trailing_bytes_after_eoi_are_dropped() {
    let jpeg = strip_dht(&encode_rgb(&textured_rgb(32, 16), 80));
    let want = decode_jpeg_luma(&jpeg).unwrap();
    let mut zeros = jpeg.clone();
    zeros.extend_from_slice(&[0; 512]);
    assert_eq!(decode_jpeg_luma(&zeros).unwrap(), want);
    let mut garbage = jpeg.clone();
    garbage.extend_from_slice(&[0xFF, 0xD8, 0x12, 0xFF, 0xD9, 0x77, 0xFF]);
    assert_eq!(decode_jpeg_luma(&garbage).unwrap(), want);
}

#[test]
fn an_eoi_inside_an_app_segment_does_not_end_the_frame() {
    let jpeg = encode_rgb(&textured_rgb(32, 16), 80);
    // An APP1 holding a thumbnail-like payload with its own SOI/EOI, inserted after SOI.
    let payload = [0xFF, 0xD8, 0x01, 0x02, 0xFF, 0xD9];
    let mut app1 = vec![0xFF, 0xE1];
    app1.extend_from_slice(&((payload.len() + 2) as u16).to_be_bytes());
    app1.extend_from_slice(&payload);
    let mut with_app = jpeg[..2].to_vec();
    with_app.extend_from_slice(&app1);
    with_app.extend_from_slice(&jpeg[2..]);
    assert_eq!(
        decode_jpeg_luma(&with_app).unwrap(),
        decode_jpeg_luma(&jpeg).unwrap()
    );
}

#[test]
fn truncated_and_non_jpeg_data_are_refused_with_what_is_wrong() {
    let jpeg = strip_dht(&encode_rgb(&textured_rgb(32, 16), 80));
    for cut in [jpeg.len() - 2, jpeg.len() / 2, 30, 5] {
        let e = decode_jpeg_luma(&jpeg[..cut]).unwrap_err();
        assert!(e.contains("truncated"), "cut {cut}: {e}");
    }
    let e = decode_jpeg_luma(&[1, 2, 3, 4, 5]).unwrap_err();
    assert!(e.contains("start-of-image"), "{e}");
    let e = decode_jpeg_luma(&[0xFF, 0xD8, 0xFF, 0xD9]).unwrap_err();
    assert!(e.contains("no SOS"), "{e}");
    let e = decode_jpeg_luma(&[0xFF, 0xD8, 0x00, 0x00, 0xFF, 0xD9]).unwrap_err();
    assert!(e.contains("marker should start"), "{e}");
}

#[test]
fn image_files_go_through_the_same_path() {
    let dir = tempfile::tempdir().unwrap();
    let jpeg = encode_rgb(&textured_rgb(32, 16), 80);
    let bare = dir.path().join("frame.jpg");
    std::fs::write(&bare, strip_dht(&jpeg)).unwrap();
    assert_eq!(
        read_luma_file(&bare).unwrap(),
        decode_jpeg_luma(&jpeg).unwrap()
    );
    let png = dir.path().join("grey.png");
    let img = GrayImage::from_fn(5, 4, |x, y| Luma([(x * 40 + y) as u8]));
    img.save(&png).unwrap();
    assert_eq!(read_luma_file(&png).unwrap(), img);
    let e = read_luma_file(&dir.path().join("missing.jpg"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing.jpg") && e.contains("cannot read"),
        "{e}"
    );
}

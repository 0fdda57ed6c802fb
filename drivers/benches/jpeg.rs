//! Decode time of one 640×480 colour MJPEG frame: the former path (`image` decodes to RGB,
//! then converted to luma) against the one JPEG path of `drivers::camera::jpeg` (luma only),
//! and the same frame without Huffman tables (the standard tables inserted first).
//!
//! Run: `cargo bench -p drivers --bench jpeg` (short: append `-- --warm-up-time 1 --measurement-time 3`).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use drivers::camera::decode_jpeg_luma;
use image::codecs::jpeg::JpegEncoder;
use image::{ExtendedColorType, RgbImage};

/// A textured colour scene (gradients, a checkerboard, pseudo-random speckle), JPEG quality 85.
fn frame() -> Vec<u8> {
    let mut seed = 0x2545_f491_u32;
    let img = RgbImage::from_fn(640, 480, |x, y| {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        let check = if ((x / 40) + (y / 40)) % 2 == 0 {
            60
        } else {
            190
        };
        let n = (seed % 24) as u8;
        image::Rgb([
            (check as u8).wrapping_add(n),
            ((x * 255 / 640) as u8).wrapping_add(n),
            ((y * 255 / 480) as u8).wrapping_add(n / 2),
        ])
    });
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, 85)
        .encode(img.as_raw(), 640, 480, ExtendedColorType::Rgb8)
        .expect("encode");
    out
}

/// The frame with its DHT segments removed, as a table-less UVC camera sends it.
fn without_tables(jpeg: &[u8]) -> Vec<u8> {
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
    out
}

fn decode(c: &mut Criterion) {
    let jpeg = frame();
    let bare = without_tables(&jpeg);
    let mut group = c.benchmark_group("mjpeg_640x480");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    group.bench_function("before_rgb_then_luma", |b| {
        b.iter(|| {
            image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
                .expect("decode")
                .to_luma8()
        })
    });
    group.bench_function("after_luma_only", |b| {
        b.iter(|| decode_jpeg_luma(&jpeg).expect("decode"))
    });
    group.bench_function("after_luma_only_no_dht", |b| {
        b.iter(|| decode_jpeg_luma(&bare).expect("decode"))
    });
    group.finish();
    eprintln!(
        "frame: {} bytes ({} without tables)",
        jpeg.len(),
        bare.len()
    );
}

criterion_group!(benches, decode);
criterion_main!(benches);

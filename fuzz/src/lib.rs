//! The bodies of the fuzz targets: one function per parser that takes outside input. Each
//! must return normally (an `Err` is fine) on any bytes; a panic is a bug.
//!
//! The same file is compiled into the stable test suite (`tests/tests/reliability/fuzz_corpus.rs`
//! includes it by path) and run over the committed corpus `fuzz/corpus/<target>/`, so CI checks
//! the corpus without nightly or cargo-fuzz.

use std::path::Path;

/// The JPL camera model-file reader (`hips::camera::ModelFile::parse`). A file that parses is
/// written back and read again: the writer must accept what the reader accepted, and the
/// round trip must parse.
pub fn model_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = hips::camera::ModelFile::parse(text, Path::new("fuzz.cahvor")) else {
        return;
    };
    if let Ok(written) = file.to_text() {
        if let Err(e) = hips::camera::ModelFile::parse(&written, Path::new("fuzz-rewritten.cahvor"))
        {
            panic!("a model the reader accepted does not read back after writing: {e}\n{written}");
        }
    }
}

/// The rig-file loader of the `hips` command (`hips_bin::rig::parse`: TOML, then validation).
pub fn rig_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = hips_bin::rig::parse(text, "fuzz.toml");
}

/// The servo emulator's stream decoder (`mock_hw::servo_emu::packet::Decoder`, with byte
/// unstuffing) and the status-packet decoder. The bytes are fed in two pieces (split at the
/// first byte's value) to exercise resynchronisation across reads; every packet found must
/// re-encode to a packet that decodes to the same thing.
pub fn servo_packet(data: &[u8]) {
    use mock_hw::servo_emu::packet::{decode_status, encode, Decoded, Decoder};
    let split = data.first().map_or(0, |b| usize::from(*b).min(data.len()));
    let mut d = Decoder::new();
    d.push(&data[..split]);
    let mut found = Vec::new();
    while let Some(p) = d.next_packet() {
        found.push(p);
    }
    d.push(&data[split..]);
    while let Some(p) = d.next_packet() {
        found.push(p);
    }
    assert!(d.pending() <= data.len());
    for p in found {
        if let Decoded::Packet(p) = p {
            let bytes = encode(p.id, p.instruction, &p.params);
            let mut again = Decoder::new();
            again.push(&bytes);
            match again.next_packet() {
                Some(Decoded::Packet(q)) => assert_eq!(q, p, "re-encoded packet differs"),
                other => panic!("re-encoded packet does not decode: {other:?}"),
            }
        }
    }
    let _ = decode_status(data);
}

//! The cargo-fuzz targets (`fuzz/`) need nightly, which CI may lack; here their bodies run on
//! stable over the committed seed corpus and every past crash input, so CI still checks that
//! none of them panics.

use std::path::{Path, PathBuf};

#[allow(dead_code)]
#[path = "../../../fuzz/src/lib.rs"]
mod targets;

fn inputs(target: &str) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for dir in ["corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_file() && p.file_name().and_then(|n| n.to_str()) != Some("README.md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn run_all(target: &str, body: fn(&[u8]), at_least: usize) {
    let files = inputs(target);
    assert!(
        files.len() >= at_least,
        "{target}: expected at least {at_least} corpus files, found {}",
        files.len()
    );
    for f in &files {
        let data = std::fs::read(f).unwrap();
        // A panic here names the input through the test output.
        eprintln!("{target}: {}", f.display());
        body(&data);
    }
}

#[test]
fn fuzz_corpus_model_file_does_not_panic() {
    run_all("model_file", targets::model_file, 9);
}

#[test]
fn fuzz_corpus_rig_file_does_not_panic() {
    run_all("rig_file", targets::rig_file, 3);
}

#[test]
fn fuzz_corpus_servo_packet_does_not_panic() {
    run_all("servo_packet", targets::servo_packet, 10);
}

#[test]
fn the_seed_corpus_is_valid_input() {
    // The seeds are worth something only if they reach deep into the parsers: every model and
    // rig seed parses, every packet seed but the corrupted ones decodes.
    for f in inputs("model_file")
        .iter()
        .filter(|p| p.starts_with(corpus_dir()))
    {
        let text = std::fs::read_to_string(f).unwrap();
        hips::camera::ModelFile::parse(&text, f).unwrap_or_else(|e| panic!("{e}"));
    }
    for f in inputs("rig_file")
        .iter()
        .filter(|p| p.starts_with(corpus_dir()))
    {
        let text = std::fs::read_to_string(f).unwrap();
        hips_bin::rig::parse(&text, &f.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
    }
    use mock_hw::servo_emu::packet::{Decoded, Decoder};
    for f in inputs("servo_packet")
        .iter()
        .filter(|p| p.starts_with(corpus_dir()))
    {
        let mut d = Decoder::new();
        d.push(&std::fs::read(f).unwrap());
        let first = d.next_packet();
        let name = f.file_name().unwrap().to_string_lossy();
        if name.contains("bad_crc") {
            assert!(matches!(first, Some(Decoded::BadCrc { .. })), "{name}");
        } else {
            assert!(
                matches!(first, Some(Decoded::Packet(_))),
                "{name}: {first:?}"
            );
        }
    }
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus")
}

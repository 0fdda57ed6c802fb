//! Files a power cut must not leave half written: `plan.json` (resume needs it) and the left
//! and right camera models (a mismatched pair would triangulate wrongly without a word).
//!
//! [`write_synced`] writes a temporary file, fsyncs it, renames it over the target and fsyncs
//! the folder, so the target holds either the old or the new bytes, never a torn or empty file.
//!
//! A model pair is two files, and two renames cannot be made one. So [`write_model_pair`]
//! writes both models to temporary files (synced), then the manifest `models.json` naming
//! both files with a hash of their bytes (synced, renamed), then renames the two models, then
//! syncs the folder. [`check_model_pair`], run before a pair is used, compares both files
//! with the manifest: a crash at any point leaves either a matching pair or a pair the check
//! refuses, naming the file that does not match.

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The manifest of a model pair.
pub const PAIR_FILE: &str = "models.json";

/// FNV-1a, 64 bit, of `bytes` (enough to tell two model files apart; not a security hash).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing the folder {}", dir.display()))
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Write `bytes` to `path.tmp` and fsync it, without renaming.
fn write_tmp(path: &Path, bytes: &[u8]) -> Result<std::path::PathBuf> {
    let mut name = path
        .file_name()
        .context("a path naming no file")?
        .to_owned();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .with_context(|| format!("writing {}", tmp.display()))?;
    Ok(tmp)
}

/// Replace `path` with `bytes` durably (temporary file, fsync, rename, fsync of the folder).
pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = write_tmp(path, bytes)?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))?;
    sync_dir(folder_of(path))
}

#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct PairEntry {
    file: String,
    fnv1a64: String,
}

#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct Pair {
    left: PairEntry,
    right: PairEntry,
}

/// Write the left and right model texts into `dir` under `names` as one pair (see the module
/// docs).
pub fn write_model_pair(dir: &Path, names: [&str; 2], texts: [&str; 2]) -> Result<()> {
    let entry = |k: usize| PairEntry {
        file: names[k].to_string(),
        fnv1a64: format!("{:016x}", fnv1a64(texts[k].as_bytes())),
    };
    let tmps = [
        write_tmp(&dir.join(names[0]), texts[0].as_bytes())?,
        write_tmp(&dir.join(names[1]), texts[1].as_bytes())?,
    ];
    let pair = Pair {
        left: entry(0),
        right: entry(1),
    };
    write_synced(
        &dir.join(PAIR_FILE),
        serde_json::to_string_pretty(&pair)?.as_bytes(),
    )?;
    for (tmp, name) in tmps.iter().zip(names) {
        std::fs::rename(tmp, dir.join(name))
            .with_context(|| format!("renaming into {}", dir.join(name).display()))?;
    }
    sync_dir(dir)
}

/// Check that the left and right model files in `dir` are the pair its `models.json` names.
/// A folder without a manifest (older runs, hand-made models) passes.
pub fn check_model_pair(dir: &Path) -> Result<()> {
    let path = dir.join(PAIR_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let pair: Pair =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    for e in [&pair.left, &pair.right] {
        let f = dir.join(&e.file);
        let bytes = std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?;
        let found = format!("{:016x}", fnv1a64(&bytes));
        if found != e.fnv1a64 {
            bail!(
                "{} is not the file {} names (hash {found}, expected {}): writing the model \
                 pair was interrupted, so left and right may not belong together; write them \
                 again (hips refit)",
                f.display(),
                path.display(),
                e.fnv1a64
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("hips-durable-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_pair_torn_by_a_crash_between_the_renames_is_refused() {
        let d = dir("pair");
        write_model_pair(&d, ["left.cahvor", "right.cahvor"], ["L1", "R1"]).unwrap();
        check_model_pair(&d).unwrap();
        // A crash after the manifest and the left rename of a second write: right is old.
        let tmp_left = write_tmp(&d.join("left.cahvor"), b"L2").unwrap();
        let _ = write_tmp(&d.join("right.cahvor"), b"R2").unwrap();
        let pair = Pair {
            left: PairEntry {
                file: "left.cahvor".into(),
                fnv1a64: format!("{:016x}", fnv1a64(b"L2")),
            },
            right: PairEntry {
                file: "right.cahvor".into(),
                fnv1a64: format!("{:016x}", fnv1a64(b"R2")),
            },
        };
        write_synced(
            &d.join(PAIR_FILE),
            serde_json::to_string(&pair).unwrap().as_bytes(),
        )
        .unwrap();
        std::fs::rename(tmp_left, d.join("left.cahvor")).unwrap();
        let e = check_model_pair(&d).unwrap_err().to_string();
        assert!(
            e.contains("right.cahvor") && e.contains("interrupted"),
            "{e}"
        );
        // Written again whole: a pair.
        write_model_pair(&d, ["left.cahvor", "right.cahvor"], ["L2", "R2"]).unwrap();
        check_model_pair(&d).unwrap();
        assert_eq!(
            std::fs::read_to_string(d.join("right.cahvor")).unwrap(),
            "R2"
        );
    }

    #[test]
    fn write_synced_replaces_whole_files_and_leaves_no_temporary() {
        let d = dir("synced");
        let p = d.join("plan.json");
        write_synced(&p, b"one").unwrap();
        write_synced(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!d.join("plan.json.tmp").exists());
    }
}

//! The layout of a recorded stereo folder, shared by [`super::ReplayCamera`] and
//! [`super::PairRecorder`].
//!
//! ```text
//! DIR/index.jsonl           one JSON object per line, one line per pair, in capture order
//! DIR/000000_left.png       8-bit grayscale PNGs, named by the line
//! DIR/000000_right.png
//! ```
//!
//! A line: `{"seq":0,"left":"000000_left.png","right":"000000_right.png",
//! "t_left_ns":123456789,"t_right_ns":123460000,"left_sequence":17,"right_sequence":17}`.
//! `seq` counts pairs from 0 and strictly increases; `left`/`right` are file names relative to
//! DIR (no `/`, no `..`); `t_*_ns` are the frames' timestamps on the cameras' clock in
//! nanoseconds; `*_sequence` are the devices' frame sequence numbers (optional, default 0).
//! Blank lines are ignored. A line is written only after both images are on disk, so a crash
//! never leaves a line naming a missing file.

use std::path::{Component, Path};

use serde::{Deserialize, Serialize};

use crate::DriverError;

/// Name of the index file inside a recording folder.
pub const INDEX_FILE: &str = "index.jsonl";

/// One line of `index.jsonl`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairRecord {
    /// Pair number, from 0, strictly increasing.
    pub seq: u64,
    /// Left image file name, relative to the folder.
    pub left: String,
    /// Right image file name, relative to the folder.
    pub right: String,
    /// Left frame timestamp (ns, camera clock).
    pub t_left_ns: u64,
    /// Right frame timestamp (ns, camera clock).
    pub t_right_ns: u64,
    /// Left device frame sequence number.
    #[serde(default)]
    pub left_sequence: u64,
    /// Right device frame sequence number.
    #[serde(default)]
    pub right_sequence: u64,
}

impl PairRecord {
    /// The file names the recorder gives pair `seq`.
    pub fn file_names(seq: u64) -> (String, String) {
        (format!("{seq:06}_left.png"), format!("{seq:06}_right.png"))
    }

    /// The file names of pair `seq` recorded raw (the cameras' own MJPEG bytes).
    pub fn raw_file_names(seq: u64) -> (String, String) {
        (format!("{seq:06}_left.jpg"), format!("{seq:06}_right.jpg"))
    }
}

fn plain_file_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(Component::Normal(_)), None)
    )
}

/// Parse an index; `file` only names it in errors. Checks JSON, fields, file names and the
/// order of `seq`; errors name the 1-based line.
pub fn parse_index(text: &str, file: &Path) -> Result<Vec<PairRecord>, DriverError> {
    Ok(parse_index_lines(text, file)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// As [`parse_index`], each record with its 1-based line number.
pub fn parse_index_lines(text: &str, file: &Path) -> Result<Vec<(usize, PairRecord)>, DriverError> {
    let mut records: Vec<(usize, PairRecord)> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let fail = |what: String| DriverError::ReplayIndex {
            file: file.to_path_buf(),
            line: line_no,
            what,
        };
        if line.trim().is_empty() {
            continue;
        }
        let rec: PairRecord =
            serde_json::from_str(line).map_err(|e| fail(format!("not a pair record: {e}")))?;
        for name in [&rec.left, &rec.right] {
            if !plain_file_name(name) {
                return Err(fail(format!(
                    "image `{name}` must be a file name inside the folder"
                )));
            }
        }
        if let Some((_, prev)) = records.last() {
            if rec.seq <= prev.seq {
                return Err(fail(format!(
                    "seq {} does not follow seq {} of the line before",
                    rec.seq, prev.seq
                )));
            }
        }
        records.push((line_no, rec));
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn line(seq: u64) -> String {
        let (l, r) = PairRecord::file_names(seq);
        serde_json::to_string(&PairRecord {
            seq,
            left: l,
            right: r,
            t_left_ns: 1000 + seq,
            t_right_ns: 2000 + seq,
            left_sequence: seq,
            right_sequence: seq,
        })
        .unwrap()
    }

    #[test]
    fn a_corrupt_line_is_named() {
        let text = format!("{}\n{}\n{{\"seq\": 2, \"left\": \n", line(0), line(1));
        let e = parse_index(&text, Path::new("/rec/index.jsonl")).unwrap_err();
        match &e {
            DriverError::ReplayIndex { line, .. } => assert_eq!(*line, 3),
            other => panic!("{other}"),
        }
        assert!(e.to_string().starts_with("/rec/index.jsonl:3:"), "{e}");
    }

    #[test]
    fn missing_fields_unknown_fields_and_bad_names_are_refused() {
        let p = Path::new("i.jsonl");
        let missing = r#"{"seq":0,"left":"a.png","right":"b.png","t_left_ns":1}"#;
        assert!(parse_index(missing, p)
            .unwrap_err()
            .to_string()
            .contains("t_right_ns"));
        let extra =
            r#"{"seq":0,"left":"a.png","right":"b.png","t_left_ns":1,"t_right_ns":2,"x":1}"#;
        assert!(parse_index(extra, p).is_err());
        let escape = r#"{"seq":0,"left":"../a.png","right":"b.png","t_left_ns":1,"t_right_ns":2}"#;
        assert!(parse_index(escape, p)
            .unwrap_err()
            .to_string()
            .contains("../a.png"));
        let abs = r#"{"seq":0,"left":"/etc/a.png","right":"b.png","t_left_ns":1,"t_right_ns":2}"#;
        assert!(parse_index(abs, p).is_err());
    }

    #[test]
    fn seq_must_increase() {
        let text = format!("{}\n{}\n", line(3), line(3));
        let e = parse_index(&text, Path::new("i")).unwrap_err().to_string();
        assert!(e.contains(":2:") && e.contains("seq 3"), "{e}");
    }

    #[test]
    fn blank_lines_are_skipped_and_line_numbers_stay_true() {
        let text = format!("{}\n\n{}\nnot json\n", line(0), line(1));
        let e = parse_index(&text, Path::new("i")).unwrap_err().to_string();
        assert!(e.starts_with("i:4:"), "{e}");
    }

    proptest! {
        #[test]
        fn records_round_trip(seqs in proptest::collection::btree_set(0u64..1_000_000, 0..20),
                              t in any::<u64>(), s in any::<u64>()) {
            let recs: Vec<PairRecord> = seqs.iter().map(|&seq| {
                let (l, r) = PairRecord::file_names(seq);
                PairRecord { seq, left: l, right: r, t_left_ns: t, t_right_ns: t / 2,
                             left_sequence: s, right_sequence: s / 3 }
            }).collect();
            let text: String = recs.iter().map(|r| serde_json::to_string(r).unwrap() + "\n").collect();
            prop_assert_eq!(parse_index(&text, Path::new("i")).unwrap(), recs);
        }
    }
}

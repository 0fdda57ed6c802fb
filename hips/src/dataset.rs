//! Recorded datasets: one JSON line per captured sample, flushed as it is captured, so a run
//! that stops or crashes keeps every sample up to the last one, and a later run can resume or
//! refit offline from the same records.
//!
//! File layout: `samples.jsonl` in a run folder. Each line is one [`SampleRecord`]. Joint
//! angles are in radians (chain convention), pixels in the project convention, times in
//! seconds since the start of the run.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};
use crate::estimate::Observation;

/// Which part of the method a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The preplanned trajectory (Static HIPS).
    Preplan,
    /// The transition trajectory of an On-Line approach.
    Transition,
    /// A backlash characterisation run.
    Backlash,
}

/// One sample: where the arm was and where the fiducial was seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Index within its run, counting from 0.
    pub index: usize,
    /// Which part of the method.
    pub phase: Phase,
    /// The commanded joint angles (rad).
    pub goal_rad: Vec<f64>,
    /// The joint angles read back at rest (rad).
    pub joints_rad: Vec<f64>,
    /// The fiducial in the left image (px), or `None` when it was not seen.
    pub left_px: Option<[f64; 2]>,
    /// The fiducial in the right image (px), or `None` when it was not seen.
    pub right_px: Option<[f64; 2]>,
    /// Capture time since the start of the run (s).
    pub time_s: f64,
    /// Free-form note (why a detection was missing, the approach step, …).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// The cameras' locked focus `[left, right]` (device units) when the sample was taken;
    /// `None` for a camera without a focus value. A fit refuses to mix focus values
    /// ([`single_focus`]).
    #[serde(default, skip_serializing_if = "no_focus")]
    pub focus: [Option<i64>; 2],
    /// A tag's four corners in the left image (px, the detector's order), when it has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_corners_px: Option<[[f64; 2]; 4]>,
    /// A tag's four corners in the right image (px, the detector's order), when it has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right_corners_px: Option<[[f64; 2]; 4]>,
}

fn no_focus(f: &[Option<i64>; 2]) -> bool {
    f.iter().all(Option::is_none)
}

/// Check that all `records` were taken at one focus, and return it (`[None, None]` for no
/// records or cameras without focus values). `path` names the dataset in the error, which
/// names the first record that differs.
pub fn single_focus(records: &[SampleRecord], path: &Path) -> Result<[Option<i64>; 2]> {
    let Some(first) = records.first() else {
        return Ok([None, None]);
    };
    for (line, r) in records.iter().enumerate() {
        if let Some(k) = (0..2).find(|&k| r.focus[k] != first.focus[k]) {
            return Err(HipsError::MixedFocus {
                what: format!("{}: line {} (sample {})", path.display(), line + 1, r.index),
                camera: ["left", "right"][k].into(),
                first: first.focus[k],
                now: r.focus[k],
            });
        }
    }
    Ok(first.focus)
}

impl SampleRecord {
    /// The observation this record holds (joints read back, pixels and corners; no misses).
    pub fn observation(&self) -> Observation {
        let px = |p: Option<[f64; 2]>| p.map(|p| Vector2::new(p[0], p[1]));
        let corners = |c: Option<[[f64; 2]; 4]>| c.map(|c| c.map(|p| Vector2::new(p[0], p[1])));
        Observation {
            joints: self.joints_rad.clone(),
            pixels: [px(self.left_px), px(self.right_px)],
            misses: [None, None],
            corners: [
                corners(self.left_corners_px),
                corners(self.right_corners_px),
            ],
        }
    }

    /// The corners of `o` as a record stores them `[left, right]`.
    pub fn corners_of(o: &Observation) -> [Option<[[f64; 2]; 4]>; 2] {
        o.corners.map(|c| c.map(|c| c.map(|p| [p.x, p.y])))
    }

    fn check(&self, path: &Path, line: usize) -> Result<()> {
        let bad = |what: &str, value: f64| HipsError::Dataset {
            path: path.display().to_string(),
            line,
            reason: format!("{what} is not finite ({value})"),
        };
        for (k, v) in self.goal_rad.iter().enumerate() {
            if !v.is_finite() {
                return Err(bad(&format!("goal_rad[{k}]"), *v));
            }
        }
        for (k, v) in self.joints_rad.iter().enumerate() {
            if !v.is_finite() {
                return Err(bad(&format!("joints_rad[{k}]"), *v));
            }
        }
        for (name, px) in [("left_px", self.left_px), ("right_px", self.right_px)] {
            if let Some(q) = px {
                for (k, v) in q.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(bad(&format!("{name}[{k}]"), *v));
                    }
                }
            }
        }
        for (name, corners) in [
            ("left_corners_px", self.left_corners_px),
            ("right_corners_px", self.right_corners_px),
        ] {
            for (c, q) in corners.iter().flatten().enumerate() {
                for (k, v) in q.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(bad(&format!("{name}[{c}][{k}]"), *v));
                    }
                }
            }
        }
        if self.goal_rad.len() != self.joints_rad.len() {
            return Err(HipsError::Dataset {
                path: path.display().to_string(),
                line,
                reason: format!(
                    "goal_rad has {} joints but joints_rad has {}",
                    self.goal_rad.len(),
                    self.joints_rad.len()
                ),
            });
        }
        Ok(())
    }
}

/// Appends records to a dataset file, one flushed line each.
#[derive(Debug)]
pub struct DatasetWriter {
    path: PathBuf,
    file: File,
    count: usize,
}

impl DatasetWriter {
    /// Create a new dataset file; an existing file is an error (use [`DatasetWriter::append`]
    /// to resume), so nothing recorded is ever overwritten.
    pub fn create(path: &Path) -> Result<Self> {
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            count: 0,
        })
    }

    /// Open an existing dataset to append to it; returns the writer and the records already
    /// there (checked line by line). A last line cut short by a crash is dropped with a
    /// warning and rewritten away, so the file stays valid.
    pub fn append(path: &Path) -> Result<(Self, Vec<SampleRecord>)> {
        let (records, valid_len) = read_records(path, true)?;
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        file.set_len(valid_len).map_err(|e| io_error(path, e))?;
        let mut file = file;
        use std::io::Seek;
        file.seek(std::io::SeekFrom::End(0))
            .map_err(|e| io_error(path, e))?;
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
                count: records.len(),
            },
            records,
        ))
    }

    /// Write one record and flush it to the operating system (and to disk: `sync_data`).
    pub fn write(&mut self, record: &SampleRecord) -> Result<()> {
        record.check(&self.path, self.count + 1)?;
        let mut line = serde_json::to_string(record).map_err(|e| HipsError::Dataset {
            path: self.path.display().to_string(),
            line: self.count + 1,
            reason: e.to_string(),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data())
            .map_err(|e| io_error(&self.path, e))?;
        self.count += 1;
        Ok(())
    }

    /// Number of records in the file.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True when the file holds no record.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn io_error(path: &Path, e: std::io::Error) -> HipsError {
    HipsError::Io {
        path: path.display().to_string(),
        source: e,
    }
}

/// Read every record of a dataset file; a malformed line is an error naming the file and line.
pub fn read_dataset(path: &Path) -> Result<Vec<SampleRecord>> {
    read_records(path, false).map(|(r, _)| r)
}

/// Returns the records and the byte length of the valid prefix. With `tolerate_cut_tail`, a
/// last line without its newline that does not parse (a write cut by a crash) is dropped.
fn read_records(path: &Path, tolerate_cut_tail: bool) -> Result<(Vec<SampleRecord>, u64)> {
    let file = File::open(path).map_err(|e| io_error(path, e))?;
    let mut reader = BufReader::new(file);
    let mut records = Vec::new();
    let mut valid_len = 0u64;
    let mut line_no = 0usize;
    let mut buf = String::new();
    loop {
        buf.clear();
        let n = reader.read_line(&mut buf).map_err(|e| io_error(path, e))?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let complete = buf.ends_with('\n');
        let text = buf.trim();
        if text.is_empty() {
            valid_len += n as u64;
            continue;
        }
        match serde_json::from_str::<SampleRecord>(text) {
            Ok(rec) => {
                rec.check(path, line_no)?;
                records.push(rec);
                valid_len += n as u64;
            }
            Err(_) if tolerate_cut_tail && !complete => {
                tracing::warn!(
                    "{}: line {line_no} was cut short (a run stopped mid-write); dropped",
                    path.display()
                );
                break;
            }
            Err(e) => {
                return Err(HipsError::Dataset {
                    path: path.display().to_string(),
                    line: line_no,
                    reason: e.to_string(),
                })
            }
        }
    }
    Ok((records, valid_len))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(i: usize) -> SampleRecord {
        SampleRecord {
            index: i,
            phase: Phase::Preplan,
            goal_rad: vec![0.1, 0.2],
            joints_rad: vec![0.1001, 0.1999],
            left_px: Some([100.25, 200.5]),
            right_px: if i.is_multiple_of(2) {
                None
            } else {
                Some([1.0, 2.0])
            },
            time_s: i as f64 * 0.5,
            note: String::new(),
            focus: [None, None],
            left_corners_px: (i % 3 == 1).then_some([
                [1.5, 2.0],
                [3.25, 4.0],
                [5.0, 6.125],
                [7.0, 8.0],
            ]),
            right_corners_px: None,
        }
    }

    #[test]
    fn a_fit_refuses_samples_of_different_focus() {
        let path = Path::new("run/samples.jsonl");
        let focused = |i: usize, l: i64| SampleRecord {
            focus: [Some(l), None],
            ..rec(i)
        };
        let same = vec![focused(0, 30), focused(1, 30), focused(2, 30)];
        assert_eq!(single_focus(&same, path).unwrap(), [Some(30), None]);
        assert_eq!(single_focus(&[], path).unwrap(), [None, None]);
        let mixed = vec![focused(0, 30), focused(1, 30), focused(2, 45)];
        let e = single_focus(&mixed, path).unwrap_err();
        assert!(
            matches!(&e, HipsError::MixedFocus { first: Some(30), now: Some(45), camera, .. } if camera == "left"),
            "{e}"
        );
        assert!(e.to_string().contains("line 3"), "{e}");
        // Focus is written only when a camera has one, and read back exactly.
        let json = serde_json::to_string(&rec(0)).unwrap();
        assert!(!json.contains("focus"), "{json}");
        let back: SampleRecord =
            serde_json::from_str(&serde_json::to_string(&focused(1, 7)).unwrap()).unwrap();
        assert_eq!(back.focus, [Some(7), None]);
    }

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hips-dataset-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("samples.jsonl")
    }

    #[test]
    fn records_round_trip_exactly() {
        let p = tmp("rt");
        let mut w = DatasetWriter::create(&p).unwrap();
        for i in 0..5 {
            w.write(&rec(i)).unwrap();
        }
        let back = read_dataset(&p).unwrap();
        assert_eq!(back, (0..5).map(rec).collect::<Vec<_>>());
        // A tag's corners come back into the observation the fits use.
        let o = back[1].observation();
        assert_eq!(o.corners[0].unwrap()[1], Vector2::new(3.25, 4.0));
        assert_eq!(
            SampleRecord::corners_of(&o),
            [back[1].left_corners_px, None]
        );
        assert_eq!(back[0].observation().corners, [None, None]);
    }

    #[test]
    fn an_existing_dataset_is_never_overwritten() {
        let p = tmp("ow");
        DatasetWriter::create(&p).unwrap().write(&rec(0)).unwrap();
        assert!(DatasetWriter::create(&p).is_err());
        assert_eq!(read_dataset(&p).unwrap().len(), 1);
    }

    #[test]
    fn a_line_cut_by_a_crash_is_dropped_on_resume_and_appending_goes_on() {
        let p = tmp("cut");
        let mut w = DatasetWriter::create(&p).unwrap();
        w.write(&rec(0)).unwrap();
        w.write(&rec(1)).unwrap();
        drop(w);
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"index\":2,\"pha").unwrap();
        drop(f);
        assert!(
            read_dataset(&p).is_err(),
            "a strict read reports the cut line"
        );
        let (mut w, old) = DatasetWriter::append(&p).unwrap();
        assert_eq!(old.len(), 2);
        w.write(&rec(2)).unwrap();
        assert_eq!(
            read_dataset(&p).unwrap(),
            (0..3).map(rec).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_malformed_line_names_file_and_line() {
        let p = tmp("bad");
        let mut w = DatasetWriter::create(&p).unwrap();
        w.write(&rec(0)).unwrap();
        drop(w);
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"index\": \"x\"}\n").unwrap();
        let e = read_dataset(&p).unwrap_err().to_string();
        assert!(e.contains("samples.jsonl") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn nan_is_refused_with_the_field_named() {
        let p = tmp("nan");
        let mut w = DatasetWriter::create(&p).unwrap();
        let mut r = rec(0);
        r.joints_rad[1] = f64::NAN;
        let e = w.write(&r).unwrap_err().to_string();
        assert!(e.contains("joints_rad[1]"), "{e}");
        let mut r = rec(1);
        if let Some(c) = r.left_corners_px.as_mut() {
            c[2][1] = f64::INFINITY;
        }
        let e = w.write(&r).unwrap_err().to_string();
        assert!(e.contains("left_corners_px[2][1]"), "{e}");
        assert_eq!(w.len(), 0);
    }
}

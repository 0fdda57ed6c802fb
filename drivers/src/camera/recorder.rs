//! Recording stereo pairs into the replay layout (see [`super::replay_index`]).
//!
//! Each pair is made durable before the next: both PNGs are written to temporary names,
//! synced and renamed, then the index line is appended and synced. A crash loses at most the
//! pair being written, and never leaves an index line naming a missing or partial image.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use hips::hardware::StereoFrame;
use image::{GrayImage, ImageFormat};

use super::replay_index::{PairRecord, INDEX_FILE};
use super::{PixelFormat, RawImage};
use crate::DriverError;

/// Writes pairs into a new recording folder.
#[derive(Debug)]
pub struct PairRecorder {
    dir: PathBuf,
    index_path: PathBuf,
    index: File,
    next_seq: u64,
}

fn record_err(path: &Path, what: &str, source: std::io::Error) -> DriverError {
    DriverError::Record {
        path: path.to_path_buf(),
        what: what.into(),
        os_error: source,
    }
}

fn nanos(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl PairRecorder {
    /// Create `dir` (and parents) and a new, empty index in it. Refuses a folder that already
    /// holds a recording.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, DriverError> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| record_err(&dir, "create the folder", e))?;
        let index_path = dir.join(INDEX_FILE);
        let index = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&index_path)
            .map_err(|e| {
                let what = if e.kind() == std::io::ErrorKind::AlreadyExists {
                    "the folder already holds a recording; choose another folder or delete it"
                } else {
                    "create the index"
                };
                record_err(&index_path, what, e)
            })?;
        Ok(PairRecorder {
            dir,
            index_path,
            index,
            next_seq: 0,
        })
    }

    /// The recording folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Pairs recorded so far.
    pub fn count(&self) -> u64 {
        self.next_seq
    }

    fn write_png(&self, name: &str, image: &GrayImage) -> Result<(), DriverError> {
        let path = self.dir.join(name);
        let part = self.dir.join(format!("{name}.part"));
        let file = File::create(&part).map_err(|e| record_err(&part, "create image", e))?;
        let mut w = BufWriter::new(file);
        image
            .write_to(&mut w, ImageFormat::Png)
            .map_err(|e| record_err(&part, "encode PNG", std::io::Error::other(e)))?;
        let file = w
            .into_inner()
            .map_err(|e| record_err(&part, "write image", e.into_error()))?;
        file.sync_all()
            .map_err(|e| record_err(&part, "sync image", e))?;
        std::fs::rename(&part, &path).map_err(|e| record_err(&path, "rename image", e))
    }

    fn write_bytes(&self, name: &str, bytes: &[u8]) -> Result<(), DriverError> {
        let path = self.dir.join(name);
        let part = self.dir.join(format!("{name}.part"));
        let mut file = File::create(&part).map_err(|e| record_err(&part, "create image", e))?;
        file.write_all(bytes)
            .map_err(|e| record_err(&part, "write image", e))?;
        file.sync_all()
            .map_err(|e| record_err(&part, "sync image", e))?;
        std::fs::rename(&part, &path).map_err(|e| record_err(&path, "rename image", e))
    }

    /// Write one pair as decoded PNGs (images, then its index line, synced). Returns the
    /// index record.
    pub fn record(&mut self, pair: &StereoFrame) -> Result<PairRecord, DriverError> {
        let (left, right) = PairRecord::file_names(self.next_seq);
        self.write_png(&left, &pair.left.image)?;
        self.write_png(&right, &pair.right.image)?;
        self.append(pair, left, right)
    }

    /// Write one pair as the cameras' own MJPEG bytes (`raw`, left and right, exactly as the
    /// cameras sent them; replayed through the one JPEG decoder), then its index line.
    /// Refuses buffers that are not MJPEG.
    pub fn record_raw(
        &mut self,
        pair: &StereoFrame,
        raw: &[RawImage; 2],
    ) -> Result<PairRecord, DriverError> {
        let (left, right) = PairRecord::raw_file_names(self.next_seq);
        for (name, r) in [(&left, &raw[0]), (&right, &raw[1])] {
            if r.format != PixelFormat::Mjpeg {
                return Err(DriverError::CameraSetting {
                    setting: "raw".into(),
                    what: format!(
                        "raw recording keeps MJPEG frames; these are {} (record without --raw)",
                        r.format
                    ),
                });
            }
            self.write_bytes(name, &r.data)?;
        }
        self.append(pair, left, right)
    }

    fn append(
        &mut self,
        pair: &StereoFrame,
        left: String,
        right: String,
    ) -> Result<PairRecord, DriverError> {
        let seq = self.next_seq;
        let rec = PairRecord {
            seq,
            left,
            right,
            t_left_ns: nanos(pair.left.timestamp),
            t_right_ns: nanos(pair.right.timestamp),
            left_sequence: pair.left.sequence,
            right_sequence: pair.right.sequence,
        };
        let mut line = serde_json::to_string(&rec)
            .map_err(|e| record_err(&self.index_path, "encode index line", e.into()))?;
        line.push('\n');
        self.index
            .write_all(line.as_bytes())
            .map_err(|e| record_err(&self.index_path, "append index line", e))?;
        self.index
            .sync_data()
            .map_err(|e| record_err(&self.index_path, "sync index", e))?;
        self.next_seq += 1;
        Ok(rec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hips::hardware::Frame;
    use std::time::Duration;

    fn frame(v: u8) -> Frame {
        Frame {
            image: GrayImage::from_pixel(4, 3, image::Luma([v])),
            timestamp: Duration::from_millis(u64::from(v)),
            sequence: u64::from(v),
        }
    }

    #[test]
    fn each_record_is_on_disk_before_the_next() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = PairRecorder::create(dir.path().join("run")).unwrap();
        rec.record(&StereoFrame {
            left: frame(1),
            right: frame(2),
        })
        .unwrap();
        // Without dropping or closing the recorder, the line and images are readable.
        let text = std::fs::read_to_string(dir.path().join("run").join(INDEX_FILE)).unwrap();
        assert_eq!(text.lines().count(), 1);
        assert!(
            text.contains("\"t_left_ns\":1000000") && text.contains("000000_right.png"),
            "{text}"
        );
        assert!(dir.path().join("run/000000_left.png").is_file());
        assert!(!dir.path().join("run/000000_left.png.part").exists());
        assert_eq!(rec.count(), 1);
    }

    #[test]
    fn an_existing_recording_is_not_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        PairRecorder::create(dir.path()).unwrap();
        let e = PairRecorder::create(dir.path()).unwrap_err().to_string();
        assert!(e.contains("already holds a recording"), "{e}");
    }
}

//! The data engine's recorder (paper §3.2): every frame the server answered,
//! with the answer and the pick outcome, in a layout the training scripts
//! read back. Per trial, under `<dir>/<trial>/`:
//!
//! - `images/<seq>.png`: the workspace frame sent to the server;
//! - `labels/<seq>.txt`: YOLO labels (class 0, normalised centre and size)
//!   of the detections the cell accepted: pseudo-labels awaiting review;
//! - `frames.jsonl`: one line per frame: the answer, the choice, the
//!   outcome, `"reviewed": false` (a person later confirms or corrects);
//! - `attempts.jsonl`: one line per pick attempt with t_sense, t_compute,
//!   t_robot, outcome, scores and latent;
//! - `data.yaml`: an ultralytics dataset over `images/` and `labels/`;
//! - `trial.json`: the trial's report, written at the end.
//!
//! Files of a frame are written and synced before its JSONL line (each file
//! through a synced temporary renamed into place), and each line is synced
//! whole, so a crash loses at most the frame in flight and never leaves a
//! line naming a missing or half-written file.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use image::GrayImage;
use serde::Serialize;

/// Writes one trial's records.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    frames: File,
    attempts: File,
}

/// A detection box in frame pixels with its score, for labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LabelBox {
    /// `[x1, y1, x2, y2]` pixels.
    pub bbox: [f32; 4],
    /// The score it was accepted with.
    pub score: f32,
}

/// Writes `bytes` to `path` durably: a temporary file beside it, synced,
/// renamed over `path`, then the folder synced; a crash leaves the old file
/// or the new one, never part of one.
fn write_durable(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    {
        let mut file = File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Some(dir) = path.parent() {
        File::open(dir)?.sync_all()?;
    }
    Ok(())
}

fn open_append(path: &Path) -> std::io::Result<File> {
    OpenOptions::new().create(true).append(true).open(path)
}

impl Recorder {
    /// Creates `<root>/<trial>/` and its files (appending if they exist).
    pub fn create(root: &Path, trial: &str) -> std::io::Result<Recorder> {
        let dir = root.join(trial);
        std::fs::create_dir_all(dir.join("images"))?;
        std::fs::create_dir_all(dir.join("labels"))?;
        std::fs::write(
            dir.join("data.yaml"),
            format!(
                "# Recorded by latentpick-cell: pseudo-labels awaiting review.\npath: {}\ntrain: images\nval: images\nnames:\n  0: nut\n",
                dir.display()
            ),
        )?;
        let frames = open_append(&dir.join("frames.jsonl"))?;
        let attempts = open_append(&dir.join("attempts.jsonl"))?;
        Ok(Recorder { dir, frames, attempts })
    }

    /// The trial's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes a frame's image and labels, each synced to disk, then its
    /// JSONL line (synced too), so a line never names a file a crash lost.
    pub fn frame(
        &mut self,
        seq: u64,
        image: &GrayImage,
        accepted: &[LabelBox],
        line: &serde_json::Value,
    ) -> std::io::Result<()> {
        let stem = format!("{seq:06}");
        let mut png = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(std::io::Error::other)?;
        write_durable(&self.dir.join("images").join(format!("{stem}.png")), &png)?;
        let (w, h) = (image.width() as f32, image.height() as f32);
        let labels: String = accepted
            .iter()
            .map(|b| {
                let [x1, y1, x2, y2] = b.bbox.map(|v| v.max(0.0));
                let (x2, y2) = (x2.min(w), y2.min(h));
                format!(
                    "0 {:.6} {:.6} {:.6} {:.6}\n",
                    (x1 + x2) / 2.0 / w,
                    (y1 + y2) / 2.0 / h,
                    (x2 - x1).max(0.0) / w,
                    (y2 - y1).max(0.0) / h
                )
            })
            .collect();
        write_durable(&self.dir.join("labels").join(format!("{stem}.txt")), labels.as_bytes())?;
        Self::append(&mut self.frames, line)
    }

    /// Appends one attempt.
    pub fn attempt(&mut self, record: &impl Serialize) -> std::io::Result<()> {
        let value = serde_json::to_value(record).map_err(std::io::Error::other)?;
        Self::append(&mut self.attempts, &value)
    }

    /// Writes the trial's report (whole or not at all).
    pub fn finish(&mut self, report: &impl Serialize) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
        write_durable(&self.dir.join("trial.json"), text.as_bytes())
    }

    fn append(file: &mut File, value: &serde_json::Value) -> std::io::Result<()> {
        let mut line = serde_json::to_vec(value).map_err(std::io::Error::other)?;
        line.push(b'\n');
        file.write_all(&line)?;
        file.flush()?;
        file.sync_data()
    }
}

/// Reads a JSONL file back (for tests and tools); bad lines are errors.
pub fn read_jsonl(path: &Path) -> std::io::Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path)?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).map_err(std::io::Error::other))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_attempts_land_in_the_training_layout() {
        let root = tempfile::tempdir().expect("tempdir");
        let mut r = Recorder::create(root.path(), "trial-1").expect("create");
        let image = GrayImage::from_pixel(100, 50, image::Luma([7]));
        let boxes = [LabelBox { bbox: [10.0, 5.0, 30.0, 25.0], score: 0.9 }];
        r.frame(3, &image, &boxes, &serde_json::json!({"seq": 3})).expect("frame");
        r.attempt(&serde_json::json!({"seq": 3, "outcome": "success"})).expect("attempt");
        r.finish(&serde_json::json!({"attempts": 1})).expect("finish");
        let dir = root.path().join("trial-1");
        let label = std::fs::read_to_string(dir.join("labels/000003.txt")).expect("label");
        assert_eq!(label, "0 0.200000 0.300000 0.200000 0.400000\n");
        assert_eq!(image::open(dir.join("images/000003.png")).expect("png").into_luma8(), image);
        assert_eq!(read_jsonl(&dir.join("attempts.jsonl")).expect("read").len(), 1);
        assert!(std::fs::read_to_string(dir.join("data.yaml")).expect("yaml").contains("train: images"));
        // Reopening appends rather than truncating.
        let mut again = Recorder::create(root.path(), "trial-1").expect("reopen");
        again.attempt(&serde_json::json!({"seq": 4})).expect("attempt");
        assert_eq!(read_jsonl(&dir.join("attempts.jsonl")).expect("read").len(), 2);
    }

    #[test]
    fn durable_writes_replace_whole_files_and_leave_no_temporaries() {
        let root = tempfile::tempdir().expect("tempdir");
        let path = root.path().join("trial.json");
        write_durable(&path, b"{\"attempts\": 1}").expect("write");
        write_durable(&path, b"{\"attempts\": 2}").expect("rewrite");
        assert_eq!(std::fs::read(&path).expect("read"), b"{\"attempts\": 2}");
        let names: Vec<_> = std::fs::read_dir(root.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["trial.json".to_string()]);
        let missing = root.path().join("no-such-folder").join("x.png");
        assert!(write_durable(&missing, b"x").is_err(), "an error, not a panic");
    }
}

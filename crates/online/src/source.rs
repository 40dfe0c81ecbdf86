//! Where `egopat3d predict` gets frames: a folder of images, a video (decoded by the ffmpeg CLI),
//! or one clip of a dataset (its frames, cached landmarks and ground truth).

use std::path::{Path, PathBuf};
use std::process::Command;

use egopat3d_data::{Cache, Clip, Dataset, RecordingLandmarks};
use egopat3d_runtime::config::ExperimentConfig;
use image::DynamicImage;

use crate::error::{OnlineError, Result, io};
use crate::frame::LandmarkInput;

/// One frame of a source.
#[derive(Debug, Clone)]
pub struct SourceFrame {
    /// A name for the frame (file name, or `scene/recording/frame`).
    pub name: String,
    /// The decoded image.
    pub image: DynamicImage,
    /// Its landmarks (cached ones for a dataset clip), or detect them.
    pub landmarks: LandmarkInput,
    /// The ground-truth target in this frame's camera, when known.
    pub ground_truth: Option<[f64; 3]>,
}

/// A sequence of frames read one at a time (a 4K clip is never held whole in memory).
pub enum FrameSource {
    /// Image files in order (a folder, or the frames ffmpeg decoded into a temp folder it keeps).
    Files {
        /// The files.
        files: Vec<PathBuf>,
        /// The temp folder of a decoded video, removed when the source is dropped.
        _decoded: Option<tempfile::TempDir>,
    },
    /// One clip of a dataset.
    Clip(Box<ClipSource>),
}

/// One dataset clip with what the tester would feed the network.
pub struct ClipSource {
    /// The clip.
    pub clip: Clip,
    dataset: Dataset,
    landmarks: Option<RecordingLandmarks>,
    detect: bool,
    ground_truth: Vec<[f64; 3]>,
}

impl FrameSource {
    /// The PNG and JPEG files of `dir`, by name.
    pub fn frames_dir(dir: &Path) -> Result<Self> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io(dir, "listing frames"))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| ["png", "jpg", "jpeg"].contains(&e.to_lowercase().as_str()))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(OnlineError::Source(format!(
                "{}: no .png/.jpg/.jpeg frames",
                dir.display()
            )));
        }
        Ok(FrameSource::Files {
            files,
            _decoded: None,
        })
    }

    /// The frames of a video, decoded by the `ffmpeg` CLI into a temp folder of PNGs; a clear
    /// error when ffmpeg is not installed (`apt-get install -y ffmpeg`).
    pub fn video(file: &Path) -> Result<Self> {
        let ffmpeg = |message: String| OnlineError::Ffmpeg {
            path: file.to_path_buf(),
            message,
        };
        if !file.is_file() {
            return Err(ffmpeg("no such file".into()));
        }
        let dir =
            tempfile::tempdir().map_err(io(std::env::temp_dir(), "creating a temp folder"))?;
        let output = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(file)
            .args(["-vsync", "0", "-f", "image2"])
            .arg(dir.path().join("%06d.png"))
            .output()
            .map_err(|e| {
                ffmpeg(if e.kind() == std::io::ErrorKind::NotFound {
                    "the ffmpeg command is not installed (Debian: apt-get install -y ffmpeg)".into()
                } else {
                    e.to_string()
                })
            })?;
        if !output.status.success() {
            return Err(ffmpeg(format!(
                "ffmpeg exited with {}: {}",
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            )));
        }
        let FrameSource::Files { files, .. } =
            Self::frames_dir(dir.path()).map_err(|_| ffmpeg("ffmpeg decoded no frames".into()))?
        else {
            return Err(ffmpeg("ffmpeg decoded no frames".into()));
        };
        Ok(FrameSource::Files {
            files,
            _decoded: Some(dir),
        })
    }

    /// Clip `index` (0-based, in the clip index's order) of `split`: full-size frames, the
    /// landmarks the config's `hand.source` names (from the cache; MediaPipe when the cache has
    /// none; no hand with `hand.source = "none"`), and the ground truth.
    pub fn dataset_clip(
        config: &ExperimentConfig,
        dataset: Dataset,
        cache: &Cache,
        split: &str,
        index: usize,
    ) -> Result<Self> {
        let clips = dataset.clips(split)?.clips;
        let count = clips.len();
        let clip = clips.into_iter().nth(index).ok_or_else(|| {
            OnlineError::Source(format!(
                "split `{split}` has {count} clips; --clip {index} is out of range"
            ))
        })?;
        let ground_truth = dataset.ground_truth(&clip)?;
        let (landmarks, detect) = match config.hand.cache_params() {
            None => (None, false),
            Some(params) => {
                let entry =
                    cache.landmarks(dataset.source(), &clip.scene, &clip.recording, &params)?;
                if entry.is_none() {
                    tracing::warn!(
                        "no `{params}` landmarks cached for {}/{}; running MediaPipe Hands",
                        clip.scene,
                        clip.recording
                    );
                }
                let detect = entry.is_none();
                (entry, detect)
            }
        };
        Ok(FrameSource::Clip(Box::new(ClipSource {
            clip,
            dataset,
            landmarks,
            detect,
            ground_truth,
        })))
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        match self {
            FrameSource::Files { files, .. } => files.len(),
            FrameSource::Clip(c) => c.clip.len(),
        }
    }

    /// True when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame `i` (0-based), decoded.
    pub fn frame(&self, i: usize) -> Result<SourceFrame> {
        match self {
            FrameSource::Files { files, .. } => {
                let path = files.get(i).ok_or_else(|| {
                    OnlineError::Source(format!("frame {i} of {} requested", files.len()))
                })?;
                Ok(SourceFrame {
                    name: path
                        .file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                    image: load_image(path)?,
                    landmarks: LandmarkInput::Detect,
                    ground_truth: None,
                })
            }
            FrameSource::Clip(c) => c.frame(i),
        }
    }
}

impl ClipSource {
    fn frame(&self, i: usize) -> Result<SourceFrame> {
        let c = &self.clip;
        let number = c.start + 1 + i;
        let bytes = self.dataset.frame_bytes(&c.scene, &c.recording, number)?;
        let image = image::load_from_memory(&bytes).map_err(|e| OnlineError::Image {
            path: self.dataset.frames_file().join(self.dataset.frame_path(
                &c.scene,
                &c.recording,
                number,
            )),
            message: e.to_string(),
        })?;
        let landmarks = if self.detect {
            LandmarkInput::Detect
        } else {
            LandmarkInput::Given(
                self.landmarks
                    .as_ref()
                    .and_then(|l| l.frames.get(&number).cloned().flatten()),
            )
        };
        Ok(SourceFrame {
            name: format!("{}/{}/{number}", c.scene, c.recording),
            image,
            landmarks,
            ground_truth: self.ground_truth.get(i).copied(),
        })
    }
}

/// Decodes an image file (PNG or JPEG, any colour type).
pub fn load_image(path: &Path) -> Result<DynamicImage> {
    image::ImageReader::open(path)
        .map_err(io(path, "opening a frame"))?
        .with_guessed_format()
        .map_err(io(path, "reading a frame"))?
        .decode()
        .map_err(|e| OnlineError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frames_folder_is_read_in_name_order_and_grey_frames_decode() {
        let dir = tempfile::tempdir().unwrap();
        for (name, v) in [("b.png", 20u8), ("a.png", 10), ("c.txt", 0)] {
            let path = dir.path().join(name);
            if name.ends_with(".png") {
                image::GrayImage::from_pixel(3, 2, image::Luma([v]))
                    .save(&path)
                    .unwrap();
            } else {
                std::fs::write(&path, "not a frame").unwrap();
            }
        }
        let source = FrameSource::frames_dir(dir.path()).unwrap();
        assert_eq!(source.len(), 2);
        let first = source.frame(0).unwrap();
        assert_eq!(first.name, "a.png");
        assert_eq!(first.image.to_rgb8().get_pixel(0, 0).0, [10, 10, 10]);
        assert_eq!(first.landmarks, LandmarkInput::Detect);
        assert!(source.frame(2).is_err());
    }

    #[test]
    fn bad_sources_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let empty = FrameSource::frames_dir(dir.path()).err().unwrap();
        assert!(empty.to_string().contains("no .png"), "{empty}");
        let corrupt = dir.path().join("x.png");
        std::fs::write(&corrupt, b"\x89PNG\r\n\x1a\nbroken").unwrap();
        let e = FrameSource::frames_dir(dir.path())
            .unwrap()
            .frame(0)
            .err()
            .unwrap();
        assert!(e.to_string().contains("x.png"), "{e}");
        let video = FrameSource::video(&dir.path().join("missing.mp4"))
            .err()
            .unwrap();
        assert!(video.to_string().contains("missing.mp4"), "{video}");
    }
}

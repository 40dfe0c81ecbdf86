//! Where MediaPipe's released .tflite files live and which one each option picks.

use std::path::{Path, PathBuf};

use crate::error::HandsError;

/// Environment variable naming the models directory.
pub const MODELS_ENV: &str = "EGOPAT3D_MEDIAPIPE_MODELS";

/// The default models directory, relative to the working directory (where the fetch script writes).
pub const DEFAULT_MODELS_DIR: &str = ".cache/mediapipe-models";

pub use egopat3d_data::cache::Complexity;

/// The two model files one complexity uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelFiles {
    /// palm_detection_{lite,full}.tflite
    pub palm: PathBuf,
    /// hand_landmark_{lite,full}.tflite
    pub landmark: PathBuf,
}

/// Picks the models directory: the explicit one (flag or config key), else $EGOPAT3D_MEDIAPIPE_MODELS,
/// else [`DEFAULT_MODELS_DIR`].
pub fn models_dir(explicit: Option<&Path>) -> PathBuf {
    if let Some(dir) = explicit {
        return dir.to_path_buf();
    }
    match std::env::var_os(MODELS_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(DEFAULT_MODELS_DIR),
    }
}

/// The palm and landmark files of `complexity` in `dir`; an error naming the fetch command when one is absent.
pub fn model_files(dir: &Path, complexity: Complexity) -> Result<ModelFiles, HandsError> {
    let find = |stem: &str| {
        let file = format!("{stem}_{}.tflite", complexity.name());
        let path = dir.join(&file);
        if path.is_file() {
            Ok(path)
        } else {
            Err(HandsError::ModelMissing {
                dir: dir.to_path_buf(),
                file,
            })
        }
    };
    Ok(ModelFiles {
        palm: find("palm_detection")?,
        landmark: find("hand_landmark")?,
    })
}

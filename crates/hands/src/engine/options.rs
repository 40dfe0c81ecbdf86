//! Which engine runs the MediaPipe models and on how many threads.

use crate::error::HandsError;

/// Environment variable choosing the engine: `native` (default) or `tract`.
pub const ENGINE_ENV: &str = "EGOPAT3D_HANDS_ENGINE";

/// Environment variable giving the native engine's threads: N >= 1, or 0 for rayon's global pool.
pub const THREADS_ENV: &str = "EGOPAT3D_HANDS_THREADS";

/// The inference engine of a [`crate::Network`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// egopat3d's executor on egopat3d-kernels (the default).
    #[default]
    Native,
    /// tract-tflite after the load-time graph edits (single-threaded).
    Tract,
}

/// How a [`crate::Network`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EngineOptions {
    /// The engine.
    pub engine: Engine,
    /// Native engine threads: N >= 1 runs in a pool of its own of N threads, 0 in rayon's global
    /// pool. Tract always runs on the calling thread.
    pub threads: usize,
}

impl Default for EngineOptions {
    fn default() -> Self {
        EngineOptions {
            engine: Engine::Native,
            threads: 1,
        }
    }
}

impl EngineOptions {
    /// The defaults, overridden by $EGOPAT3D_HANDS_ENGINE and $EGOPAT3D_HANDS_THREADS when set.
    pub fn from_env() -> Result<EngineOptions, HandsError> {
        let mut options = EngineOptions::default();
        let var = |name: &'static str| {
            std::env::var_os(name)
                .filter(|v| !v.is_empty())
                .map(|v| (name, v.to_string_lossy().into_owned()))
        };
        let bad = |(var, value): (&'static str, String), expected: &'static str| {
            HandsError::BadEngineOption {
                var,
                value,
                expected,
            }
        };
        if let Some(v) = var(ENGINE_ENV) {
            options.engine = match v.1.as_str() {
                "native" => Engine::Native,
                "tract" => Engine::Tract,
                _ => return Err(bad(v, "native or tract")),
            };
        }
        if let Some(v) = var(THREADS_ENV) {
            options.threads =
                v.1.parse()
                    .map_err(|_| bad(v, "a thread count (0 = rayon's global pool)"))?;
        }
        Ok(options)
    }
}

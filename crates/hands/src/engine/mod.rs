//! One TFLite model with a fixed NHWC float input, run by the native executor (default) or tract.

mod options;
mod tract;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_tflite::tflite::TensorType;

pub use options::{ENGINE_ENV, Engine, EngineOptions, THREADS_ENV};

use crate::error::HandsError;
use crate::exec::{Executor, PlanError};
use crate::tflite::{self, Graph};

/// The native engine's worker threads: a pool of its own (`EngineOptions::threads` >= 1), or
/// rayon's global pool (0, and tract). The networks of one [`crate::Hands`] share one pool, so
/// its models run on the same threads, one after the other, and no idle worker of one model
/// spins beside the other.
#[derive(Clone, Default)]
pub struct Workers(Option<Arc<rayon::ThreadPool>>);

impl Workers {
    /// The workers `options` asks for.
    pub fn new(options: EngineOptions) -> Result<Workers, HandsError> {
        match (options.engine, options.threads) {
            (Engine::Native, threads) if threads > 0 => rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map(|pool| Workers(Some(Arc::new(pool))))
                .map_err(|e| HandsError::Threads {
                    threads,
                    reason: e.to_string(),
                }),
            _ => Ok(Workers(None)),
        }
    }

    /// `f` on these workers (directly when called from one of them).
    pub(crate) fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.0 {
            Some(pool) => pool.install(f),
            None => f(),
        }
    }
}

enum Backend {
    Native {
        exec: Box<Executor>,
        workers: Workers,
    },
    Tract(Box<tract::TractModel>),
}

/// A loaded model with a fixed NHWC float input and float outputs of known sizes.
pub struct Network {
    path: PathBuf,
    input_len: usize,
    backend: Backend,
}

/// Fails unless `g` takes one f32 tensor of `input_shape` and gives outputs of `output_lens`.
fn check_io(g: &Graph, input_shape: [usize; 4], output_lens: &[usize]) -> Result<(), String> {
    let &[input] = g.inputs.as_slice() else {
        return Err(format!("{} inputs, expected 1", g.inputs.len()));
    };
    let t = &g.tensors[input as usize];
    let shape: Vec<usize> = t.shape.iter().map(|&d| d as usize).collect();
    if shape != input_shape || t.dtype != TensorType::FLOAT32 {
        return Err(format!(
            "input {:?} {shape:?}, expected FLOAT32 {input_shape:?}",
            t.dtype
        ));
    }
    let lens: Vec<usize> = g
        .outputs
        .iter()
        .map(|&o| g.tensors[o as usize].elements())
        .collect();
    if lens != output_lens {
        return Err(format!("output sizes {lens:?}, expected {output_lens:?}"));
    }
    Ok(())
}

impl Network {
    /// Loads `path` with the engine options of the environment ([`EngineOptions::from_env`]).
    pub fn load(
        path: &Path,
        kind: &'static str,
        input_shape: [usize; 4],
        output_lens: &[usize],
    ) -> Result<Network, HandsError> {
        Network::load_with(
            path,
            kind,
            input_shape,
            output_lens,
            EngineOptions::from_env()?,
        )
    }

    /// Loads `path`, checks it takes `input_shape` and gives outputs of `output_lens` elements
    /// (else [`HandsError::WrongModel`] naming `kind`), and prepares it for `options`' engine,
    /// on workers of its own.
    pub fn load_with(
        path: &Path,
        kind: &'static str,
        input_shape: [usize; 4],
        output_lens: &[usize],
        options: EngineOptions,
    ) -> Result<Network, HandsError> {
        let workers = Workers::new(options)?;
        Network::load_on(path, kind, input_shape, output_lens, options, workers)
    }

    /// [`Network::load_with`] on `workers` (shared with other networks).
    pub fn load_on(
        path: &Path,
        kind: &'static str,
        input_shape: [usize; 4],
        output_lens: &[usize],
        options: EngineOptions,
        workers: Workers,
    ) -> Result<Network, HandsError> {
        let bytes = std::fs::read(path).map_err(|error| HandsError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let bad = |reason: String| HandsError::BadModel {
            path: path.to_path_buf(),
            reason,
        };
        let g = tflite::read_float(&bytes).map_err(bad)?;
        check_io(&g, input_shape, output_lens).map_err(|reason| HandsError::WrongModel {
            path: path.to_path_buf(),
            expected: kind,
            reason,
        })?;
        let backend = match options.engine {
            Engine::Native => {
                let exec = Executor::new(&g).map_err(|e| match e {
                    PlanError::Unsupported { index, op } => HandsError::UnsupportedOp {
                        path: path.to_path_buf(),
                        index,
                        op,
                    },
                    PlanError::Bad(reason) => bad(reason),
                })?;
                Backend::Native {
                    exec: Box::new(exec),
                    workers,
                }
            }
            Engine::Tract => Backend::Tract(Box::new(
                tract::TractModel::new(g, &input_shape).map_err(bad)?,
            )),
        };
        Ok(Network {
            path: path.to_path_buf(),
            input_len: input_shape.iter().product(),
            backend,
        })
    }

    /// Each step of the native engine with its fastest time over `rounds` runs on `input`, in
    /// milliseconds, on this network's threads; None on tract (or for an input of the wrong length).
    pub fn profile(&mut self, input: &[f32], rounds: usize) -> Option<Vec<(String, f64)>> {
        if input.len() != self.input_len {
            return None;
        }
        match &mut self.backend {
            Backend::Native { exec, workers } => {
                Some(workers.install(|| exec.profile(input, rounds)))
            }
            Backend::Tract(_) => None,
        }
    }

    /// Runs the model on one NHWC input; returns each output flattened. Non-finite outputs are an error.
    pub fn run(&mut self, input: Vec<f32>) -> Result<Vec<Vec<f32>>, HandsError> {
        let fail = |reason: String| HandsError::Inference {
            path: self.path.clone(),
            reason,
        };
        if input.len() != self.input_len {
            return Err(fail(format!(
                "input of {} values, expected {}",
                input.len(),
                self.input_len
            )));
        }
        let outputs = match &mut self.backend {
            Backend::Native { exec, workers } => workers.install(|| exec.run(&input)),
            Backend::Tract(model) => model.run(&input).map_err(fail)?,
        };
        if let Some(output) = outputs
            .iter()
            .position(|o| o.iter().any(|v| !v.is_finite()))
        {
            return Err(HandsError::NonFinite {
                path: self.path.clone(),
                output,
            });
        }
        Ok(outputs)
    }
}

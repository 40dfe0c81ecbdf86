//! The native engine: a TFLite graph run op by op on egopat3d-kernels, with the activation
//! buffers planned once at load and elementwise ops fused into their producer's output pass.

mod build;
mod conv;
mod ctx;
mod expand;
mod layout;
mod plan;
mod pointwise;

use egopat3d_kernels::{AlignedBuf, Conv2d, DepthwiseConv2d, Epilogue, Fused, Linear};

pub use ctx::PlanError;
use expand::ExpandDepthwise;
use layout::{Concat, MaxPool, Mean, Pad, Resize};
use plan::Place;
use pointwise::Post;

use crate::tflite::Graph;

/// The computation of one step, before its post ops.
pub enum Kernel {
    /// Rows times a matrix: 1x1 stride-1 CONV_2D and FULLY_CONNECTED.
    Linear {
        /// Packed weights and bias.
        linear: Linear,
        /// Rows of the input.
        rows: usize,
        /// Fused activation.
        epilogue: Epilogue,
    },
    /// Any other CONV_2D.
    Conv {
        /// The convolution.
        conv: Conv2d,
        /// Input batch, height, width.
        input: [usize; 3],
        /// Fused activation.
        epilogue: Epilogue,
        /// The im2col rows, kept across runs.
        cols: Vec<f32>,
    },
    /// DEPTHWISE_CONV_2D.
    Depthwise {
        /// The convolution.
        conv: DepthwiseConv2d,
        /// Input batch, height, width.
        input: [usize; 3],
        /// Fused activation.
        epilogue: Epilogue,
    },
    /// A 1x1 CONV_2D and the DEPTHWISE_CONV_2D over it, band by band.
    ExpandDepthwise(Box<ExpandDepthwise>),
    /// PAD.
    Pad(Pad),
    /// CONCATENATION.
    Concat(Concat),
    /// MAX_POOL_2D.
    MaxPool(MaxPool),
    /// MEAN over H, W.
    Mean(Mean),
    /// RESIZE_BILINEAR.
    Resize(Resize),
    /// The input as is (RESHAPE, and the elementwise ops left unfused).
    Copy,
}

/// The residual ADD and PRELU a Linear or Conv kernel applies in its output pass.
#[derive(Default)]
pub struct FusedPosts {
    /// The graph tensor added.
    residual: Option<usize>,
    /// Per-channel slopes.
    prelu: Option<Vec<f32>>,
}

impl FusedPosts {
    /// Takes the leading ADD / PRELU / ADD+PRELU of `posts` (the order a kernel applies them).
    fn take(posts: &mut Vec<Post>) -> FusedPosts {
        let fused = match posts.first() {
            Some(Post::Add(t)) => FusedPosts {
                residual: Some(*t),
                prelu: None,
            },
            Some(Post::Prelu(alpha)) => FusedPosts {
                residual: None,
                prelu: Some(alpha.clone()),
            },
            Some(Post::AddPrelu(t, alpha)) => FusedPosts {
                residual: Some(*t),
                prelu: Some(alpha.clone()),
            },
            _ => return FusedPosts::default(),
        };
        posts.remove(0);
        fused
    }
}

impl Kernel {
    /// Computes `out` (exactly the output tensor's length).
    fn run<'a>(
        &mut self,
        inputs: &[&[f32]],
        out: &mut [f32],
        fused: &FusedPosts,
        other: &dyn Fn(usize) -> &'a [f32],
    ) {
        let x = inputs[0];
        let fused = Fused {
            residual: fused.residual.map(other),
            prelu: fused.prelu.as_deref(),
        };
        match self {
            Kernel::Linear {
                linear,
                rows,
                epilogue,
            } => linear.forward_fused(x, *rows, out, *epilogue, fused),
            Kernel::Conv {
                conv,
                input: [n, h, w],
                epilogue,
                cols,
            } => {
                conv.forward_fused(x, *n, *h, *w, out, *epilogue, fused, cols);
            }
            Kernel::Depthwise {
                conv,
                input: [n, h, w],
                epilogue,
            } => {
                conv.forward_into(x, *n, *h, *w, out, *epilogue);
            }
            Kernel::ExpandDepthwise(f) => f.run(x, out),
            Kernel::Pad(p) => p.run(x, out),
            Kernel::Concat(c) => c.run(inputs, out),
            Kernel::MaxPool(p) => p.run(x, out),
            Kernel::Mean(m) => m.run(x, out),
            Kernel::Resize(r) => r.run(x, out),
            Kernel::Copy => out.copy_from_slice(x),
        }
    }
}

/// A lowered operator: its kernel, the tensors it reads, the post ops on its output.
pub struct Lowered {
    kernel: Kernel,
    inputs: Vec<usize>,
    posts: Vec<Post>,
}

impl Lowered {
    fn plain(kernel: Kernel, inputs: Vec<usize>) -> Lowered {
        Lowered {
            kernel,
            inputs,
            posts: Vec::new(),
        }
    }
}

/// One step of the plan: a kernel and the elementwise ops fused after it.
pub struct Step {
    /// What the step computes, for profiles: operator names and shapes.
    label: String,
    kernel: Kernel,
    inputs: Vec<usize>,
    output: usize,
    /// The post ops the kernel applies itself (Linear and Conv kernels).
    fused: FusedPosts,
    posts: Vec<Post>,
}

impl Step {
    /// Runs the kernel, then the post ops on its output.
    fn run<'a>(&mut self, inputs: &[&[f32]], out: &mut [f32], other: &dyn Fn(usize) -> &'a [f32]) {
        self.kernel.run(inputs, out, &self.fused, other);
        pointwise::apply_all(&self.posts, out, other);
    }

    /// Every tensor the step reads (kernel inputs, the fused residual and post ADD operands).
    fn reads(&self) -> impl Iterator<Item = usize> + '_ {
        self.inputs
            .iter()
            .copied()
            .chain(self.fused.residual)
            .chain(self.posts.iter().filter_map(|p| match p {
                Post::Add(t) | Post::AddPrelu(t, _) => Some(*t),
                _ => None,
            }))
    }
}

/// A graph ready to run: steps, places and preallocated buffers.
pub struct Executor {
    steps: Vec<Step>,
    places: Vec<Option<Place>>,
    /// Activation buffers, cache-line aligned for the kernels' vector loads and stores.
    slots: Vec<AlignedBuf>,
    /// The input tensor, read straight from the caller's slice.
    input: usize,
    /// Each output's tensor and place.
    outputs: Vec<(usize, Place)>,
}

impl Executor {
    /// Plans `g` (one float input); fails on an operator or form it does not implement.
    pub fn new(g: &Graph) -> Result<Executor, PlanError> {
        let &[input] = g.inputs.as_slice() else {
            return Err(PlanError::Bad(format!(
                "{} inputs, expected 1",
                g.inputs.len()
            )));
        };
        let steps = build::build(g)?;
        let lens: Vec<usize> = g.tensors.iter().map(|t| t.elements()).collect();
        let outputs: Vec<usize> = g.outputs.iter().map(|&t| t as usize).collect();
        let plan = plan::plan(&steps, input as usize, &outputs, &lens);
        let place = |t: usize| {
            plan.places[t].ok_or_else(|| {
                PlanError::Bad(format!(
                    "tensor {} is read but neither computed nor the input",
                    g.tensors[t].name
                ))
            })
        };
        for step in &steps {
            for t in step.reads() {
                place(t)?;
            }
        }
        place(input as usize)?;
        Ok(Executor {
            input: input as usize,
            outputs: outputs
                .iter()
                .map(|&t| Ok((t, place(t)?)))
                .collect::<Result<_, _>>()?,
            slots: plan
                .capacities
                .iter()
                .map(|&c| AlignedBuf::zeroed(c))
                .collect(),
            places: plan.places,
            steps,
        })
    }

    /// Runs on `input` (exactly the input tensor's length); returns each output flattened.
    pub fn run(&mut self, input: &[f32]) -> Vec<Vec<f32>> {
        self.run_timed(input, |_, _| {})
    }

    /// Runs `rounds` times on `input`; each step's label and its fastest time in milliseconds.
    pub fn profile(&mut self, input: &[f32], rounds: usize) -> Vec<(String, f64)> {
        let mut best = vec![f64::INFINITY; self.steps.len()];
        for _ in 0..rounds {
            self.run_timed(input, |i, ms| best[i] = best[i].min(ms));
        }
        self.steps
            .iter()
            .map(|s| s.label.clone())
            .zip(best)
            .collect()
    }

    /// [`Executor::run`], reporting each step's index and wall time in milliseconds to `timed`.
    fn run_timed(&mut self, input: &[f32], mut timed: impl FnMut(usize, f64)) -> Vec<Vec<f32>> {
        let graph_input = self.input;
        for (i, step) in self.steps.iter_mut().enumerate() {
            let start = std::time::Instant::now();
            // Every tensor a step reads has a place (checked in `new`), apart from its output's.
            let at = |t: usize| self.places[t].unwrap_or_default();
            let o = at(step.output);
            let mut out = std::mem::take(&mut self.slots[o.slot]);
            {
                let slots = &self.slots;
                let view = |t: usize| {
                    if t == graph_input {
                        return input;
                    }
                    let p = at(t);
                    slots[p.slot].slice(p.len)
                };
                let inputs: Vec<&[f32]> = step.inputs.iter().map(|&t| view(t)).collect();
                step.run(&inputs, out.slice_mut(o.len), &view);
            }
            self.slots[o.slot] = out;
            timed(i, start.elapsed().as_secs_f64() * 1e3);
        }
        self.outputs
            .iter()
            .map(|&(t, p)| match t == graph_input {
                true => input.to_vec(),
                false => self.slots[p.slot].slice(p.len).to_vec(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;

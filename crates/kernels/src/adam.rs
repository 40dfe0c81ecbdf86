//! One step of Adam (torch.optim.Adam with L2 weight decay added to the gradient) over a
//! parameter, its gradient and its two moments, in place and in one pass over memory. Burn's
//! Adam writes the same step as a dozen tensor operations, each a fresh buffer (and its page
//! faults) over all of the parameter's values: at full size, 260 M parameters, most of them the
//! heads', that is 1.5 s of a training step.
//!
//! The arithmetic is Burn's, operation for operation in f32, so that the two agree to rounding:
//! `g' = θ·λ + g`, `m = m·β1 + g'·(1 − β1)`, `v = v·β2 + g'²·(1 − β2)`,
//! `θ = θ − lr · (m·c) / (√v + ε·√(1 − β2ᵗ))` with `c = √(1 − β2ᵗ) / (1 − β1ᵗ)`.

use rayon::prelude::*;

use crate::error::KernelError;

/// Values per rayon task (a memory-bound pass: large enough to amortise the task).
const CHUNK: usize = 1 << 16;

/// Adam's hyper-parameters and the step number of this update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    /// The learning rate.
    pub lr: f32,
    /// β1, the first moment's decay.
    pub beta_1: f32,
    /// β2, the second moment's decay.
    pub beta_2: f32,
    /// ε, added to the second moment's root.
    pub epsilon: f32,
    /// λ, the L2 penalty added to the gradient (`None`: no decay term at all).
    pub weight_decay: Option<f32>,
    /// t, the number of this step, counting from 1.
    pub time: usize,
}

/// Updates `param`, `moment_1` and `moment_2` in place with the gradient `grad` (all of one
/// length; the moments zero before the first step).
pub fn adam_update(
    param: &mut [f32],
    grad: &[f32],
    moment_1: &mut [f32],
    moment_2: &mut [f32],
    step: &AdamStep,
) -> Result<(), KernelError> {
    for (what, len) in [
        ("gradient", grad.len()),
        ("first moment", moment_1.len()),
        ("second moment", moment_2.len()),
    ] {
        if len != param.len() {
            return Err(KernelError::InputShape {
                what: format!("Adam {what}"),
                detail: format!("holds {len} values, the parameter {}", param.len()),
            });
        }
    }
    if step.time == 0 {
        return Err(KernelError::InputShape {
            what: "Adam step".into(),
            detail: "steps count from 1".into(),
        });
    }
    let AdamStep {
        lr,
        beta_1,
        beta_2,
        epsilon,
        weight_decay,
        time,
    } = *step;
    let t = i32::try_from(time).unwrap_or(i32::MAX);
    let root_correction = (1.0 - beta_2.powi(t)).sqrt();
    let factor = root_correction / (1.0 - beta_1.powi(t));
    let shifted_epsilon = epsilon * root_correction;
    let (keep_1, keep_2) = (1.0 - beta_1, 1.0 - beta_2);
    param
        .par_chunks_mut(CHUNK)
        .zip(grad.par_chunks(CHUNK))
        .zip(moment_1.par_chunks_mut(CHUNK))
        .zip(moment_2.par_chunks_mut(CHUNK))
        .for_each(|(((p, g), m), v)| {
            for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                let g = match weight_decay {
                    Some(penalty) => *p * penalty + g,
                    None => g,
                };
                *m = *m * beta_1 + g * keep_1;
                *v = *v * beta_2 + g * g * keep_2;
                *p -= *m * factor / (v.sqrt() + shifted_epsilon) * lr;
            }
        });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_values::uniform;

    /// torch.optim.Adam's step as its documentation writes it, in f64.
    fn torch_adam(theta: &mut [f64], grads: &[Vec<f64>], step: &AdamStep) {
        let (b1, b2, eps, lr) = (
            step.beta_1 as f64,
            step.beta_2 as f64,
            step.epsilon as f64,
            step.lr as f64,
        );
        let (mut m, mut v) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
        for (t, grad) in grads.iter().enumerate() {
            let t = t as i32 + 1;
            for i in 0..theta.len() {
                let g = grad[i] + step.weight_decay.map_or(0.0, f64::from) * theta[i];
                m[i] = b1 * m[i] + (1.0 - b1) * g;
                v[i] = b2 * v[i] + (1.0 - b2) * g * g;
                let m_hat = m[i] / (1.0 - b1.powi(t));
                let v_hat = v[i] / (1.0 - b2.powi(t));
                theta[i] -= lr * m_hat / (v_hat.sqrt() + eps);
            }
        }
    }

    #[test]
    fn five_steps_match_torch_adams_formula() {
        // More values than a chunk, so that several tasks run; decay on and off.
        let n = CHUNK + 1000;
        for weight_decay in [None, Some(0.01)] {
            let step = |time| AdamStep {
                lr: 1e-3,
                beta_1: 0.9,
                beta_2: 0.999,
                epsilon: 1e-8,
                weight_decay,
                time,
            };
            let start = uniform(n, 7);
            let grads: Vec<Vec<f32>> = (0..5).map(|s| uniform(n, 100 + s)).collect();
            let mut theta = start.clone();
            let (mut m, mut v) = (vec![0f32; n], vec![0f32; n]);
            for (t, g) in grads.iter().enumerate() {
                adam_update(&mut theta, g, &mut m, &mut v, &step(t + 1)).unwrap();
            }
            let mut reference: Vec<f64> = start.iter().map(|&x| x as f64).collect();
            let grads64: Vec<Vec<f64>> = grads
                .iter()
                .map(|g| g.iter().map(|&x| x as f64).collect())
                .collect();
            torch_adam(&mut reference, &grads64, &step(1));
            // Five steps of lr 1e-3 move each value by up to 5e-3; f32 keeps that to ~1e-7.
            for (i, (&ours, &theirs)) in theta.iter().zip(&reference).enumerate() {
                assert!(
                    (ours as f64 - theirs).abs() < 1e-6,
                    "value {i} ({weight_decay:?}): {ours} vs {theirs}"
                );
            }
            // Against a step that did nothing: each of five steps moves a value by about lr.
            let moved = theta
                .iter()
                .zip(&start)
                .map(|(a, b)| (a - b).abs())
                .sum::<f32>();
            assert!(moved / n as f32 > 1e-3, "mean step {}", moved / n as f32);
        }
    }

    #[test]
    fn wrong_lengths_and_step_zero_are_named() {
        let step = AdamStep {
            lr: 1e-3,
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            weight_decay: None,
            time: 1,
        };
        let (mut p, mut m, mut v) = (vec![0f32; 4], vec![0f32; 4], vec![0f32; 3]);
        let e = adam_update(&mut p, &[0.0; 4], &mut m, &mut v, &step).unwrap_err();
        assert!(e.to_string().contains("second moment"), "{e}");
        let mut v = vec![0f32; 4];
        let e = adam_update(
            &mut p,
            &[0.0; 4],
            &mut m,
            &mut v,
            &AdamStep { time: 0, ..step },
        )
        .unwrap_err();
        assert!(e.to_string().contains("count from 1"), "{e}");
    }
}

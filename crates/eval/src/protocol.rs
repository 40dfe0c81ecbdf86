//! The paper's evaluation protocol (the authors' eval.py): per-frame errors, ten stages of
//! normalized time with inclusive edges, and the weighted Overall.

/// Number of stages of normalized time (10%, 20%, ..., 100%).
pub const STAGES: usize = 10;

/// Ten per-stage values; `None` where a stage holds no frame (or no clip).
pub type Stages = [Option<f64>; STAGES];

/// Edge `k` (k = 0..=10) of the stages: the float nearest k/10, as eval.py's
/// `np.around(np.arange(0, 1.1, 0.1), decimals=3)` yields (not `0.1 * k`, which gives 0.30000000000000004).
pub fn stage_edge(k: usize) -> f64 {
    k as f64 / 10.0
}

/// Normalized time of step `i` of a clip of `n` frames: `i / (n - 1)`, one IEEE division as
/// numpy's `np.arange(0, n) / (n - 1)`. `None` for `n = 1`, where eval.py gets 0/0 = NaN and
/// the frame falls in no stage.
pub fn normalized_time(i: usize, n: usize) -> Option<f64> {
    (n > 1).then(|| i as f64 / (n - 1) as f64)
}

/// Whether normalized time `x` lies in stage `b`: `b/10 <= x <= (b+1)/10`, both ends inclusive.
pub fn in_stage(x: f64, b: usize) -> bool {
    stage_edge(b) <= x && x <= stage_edge(b + 1)
}

/// Per-frame L2 distance |P_i - P_i^gt| (metres).
pub fn frame_errors(pred: &[[f64; 3]], gt: &[[f64; 3]]) -> Vec<f64> {
    pred.iter()
        .zip(gt)
        .map(|(p, g)| {
            let d: f64 = (0..3).map(|k| (p[k] - g[k]).powi(2)).sum();
            d.sqrt()
        })
        .collect()
}

/// A clip's stage values: the mean error of the frames in each stage (`None` when empty).
pub fn clip_stages(errors: &[f64]) -> Stages {
    let n = errors.len();
    let mut acc = MeanAcc::default();
    for (i, &e) in errors.iter().enumerate() {
        if let Some(x) = normalized_time(i, n) {
            for b in 0..STAGES {
                if in_stage(x, b) {
                    acc.add(b, e);
                }
            }
        }
    }
    acc.means()
}

/// Per stage, the mean over the items that have a value there (eval.py skips NaN clip means).
pub fn mean_stages<'a>(items: impl IntoIterator<Item = &'a Stages>) -> Stages {
    let mut acc = MeanAcc::default();
    for item in items {
        for (b, v) in item.iter().enumerate() {
            if let Some(v) = v {
                acc.add(b, *v);
            }
        }
    }
    acc.means()
}

/// The weights of Overall: numpy's `linspace(2, 1, 10)` (start + i * step, last = stop).
pub fn stage_weights() -> [f64; STAGES] {
    let step = (1.0 - 2.0) / (STAGES - 1) as f64;
    let mut w = [0.0; STAGES];
    for (i, w) in w.iter_mut().enumerate() {
        *w = i as f64 * step + 2.0;
    }
    w[STAGES - 1] = 1.0;
    w
}

/// Overall: the mean of the ten stage values weighted by `linspace(2, 1, 10)`.
pub fn overall(stages: &[f64; STAGES]) -> f64 {
    let w = stage_weights();
    let num: f64 = stages.iter().zip(&w).map(|(s, w)| s * w).sum();
    num / w.iter().sum::<f64>()
}

/// Running sums and counts per stage.
#[derive(Default)]
struct MeanAcc {
    sum: [f64; STAGES],
    count: [usize; STAGES],
}

impl MeanAcc {
    fn add(&mut self, b: usize, v: f64) {
        self.sum[b] += v;
        self.count[b] += 1;
    }

    fn means(&self) -> Stages {
        std::array::from_fn(|b| (self.count[b] > 0).then(|| self.sum[b] / self.count[b] as f64))
    }
}

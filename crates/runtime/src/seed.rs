//! Seeds derived from words: every random draw of a run is a function of (seed, epoch, step, ...).

/// Mixes words into one 64-bit seed (SplitMix64 finalizer over a running sum).
pub fn mix_seed(words: &[u64]) -> u64 {
    let mut h: u64 = 0x9E37_79B9_7F4A_7C15;
    for &w in words {
        h = h.wrapping_add(w).wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
    }
    h
}

/// Runs `draw` with Burn's generator seeded to `seed`, no other `seeded` call in between: Burn's
/// generator is one per process, so two threads that seed and draw at once would interleave.
pub fn seeded<T>(device: &burn::prelude::Device, seed: u64, draw: impl FnOnce() -> T) -> T {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = GENERATOR
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    device.seed(seed);
    draw()
}

/// Draws every parameter of `module` that is still lazily uninitialized, now (Burn creates
/// parameters at their first use: a model built under [`seeded`] and used later would draw
/// outside it).
pub fn materialize<M: burn::module::Module>(module: &M) {
    struct Touch;
    impl burn::module::ModuleVisitor for Touch {
        fn visit_float<const D: usize>(
            &mut self,
            param: &burn::module::Param<burn::prelude::Tensor<D>>,
        ) {
            let _ = param.val();
        }
    }
    module.visit(&mut Touch);
}

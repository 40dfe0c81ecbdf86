//! Deterministic epoch order: a permutation drawn from (seed, epoch) alone, so a resumed run
//! shuffles exactly as an uninterrupted one without storing an RNG stream.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

pub use egopat3d_runtime::seed::mix_seed;

/// Clip indices of epoch `epoch` (0-based) of `n` clips, shuffled from (seed, epoch).
pub fn epoch_order(seed: u64, epoch: usize, n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[seed, epoch as u64, 0x5348_5546]));
    order.shuffle(&mut rng);
    order
}

/// Splits an order into batches of `batch_size`; a trailing batch of one clip is dropped
/// (BatchNorm cannot train on one sample), any other short tail is kept.
pub fn batches(order: &[usize], batch_size: usize) -> Vec<Vec<usize>> {
    order
        .chunks(batch_size.max(1))
        .filter(|b| b.len() > 1 || batch_size == 1)
        .map(<[usize]>::to_vec)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_a_permutation_fixed_by_seed_and_epoch() {
        let a = epoch_order(1, 0, 50);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
        assert_eq!(a, epoch_order(1, 0, 50));
        assert_ne!(a, epoch_order(1, 1, 50));
        assert_ne!(a, epoch_order(2, 0, 50));
    }

    #[test]
    fn batches_drop_only_a_single_tail() {
        let order: Vec<usize> = (0..17).collect();
        let b = batches(&order, 8);
        assert_eq!(b.iter().map(Vec::len).collect::<Vec<_>>(), vec![8, 8]);
        let b = batches(&order[..15], 8);
        assert_eq!(b.iter().map(Vec::len).collect::<Vec<_>>(), vec![8, 7]);
        assert_eq!(batches(&order[..3], 1).len(), 3);
    }
}

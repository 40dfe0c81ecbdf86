//! k nearest neighbours as the reference's `knn_point` (`topk(k, largest = False)` of the squared
//! distances): for each query the indices of its k closest points, nearest first, ties by index.
//! The reference leaves the order unsorted; every use of it (a sum and a maximum over the
//! neighbours) is order-free.

use rayon::prelude::*;

use super::points;
use crate::KernelError;

/// Queries per rayon task.
const TASK_QUERIES: usize = 16;

/// Writes the `k` nearest points of `xyz` ([N, 3]) to each query of `queries` ([S, 3]) into `out`
/// ([S, k] row-major).
pub fn nearest_neighbours(
    xyz: &[f32],
    queries: &[f32],
    k: usize,
    out: &mut [u32],
) -> Result<(), KernelError> {
    let n = points("nearest neighbours (points)", xyz)?;
    let s = points("nearest neighbours (queries)", queries)?;
    if k == 0 || k > n || out.len() != s * k {
        return Err(KernelError::InputShape {
            what: "nearest neighbours".into(),
            detail: format!(
                "{k} neighbours of {s} queries among {n} points into {} outputs: need \
                 1 <= k <= points and queries x k outputs",
                out.len()
            ),
        });
    }
    out.par_chunks_mut(TASK_QUERIES * k)
        .enumerate()
        .for_each(|(task, rows)| {
            let mut order: Vec<(f32, u32)> = Vec::with_capacity(n);
            for (r, row) in rows.chunks_mut(k).enumerate() {
                let q = &queries[3 * (task * TASK_QUERIES + r)..][..3];
                order.clear();
                order.extend(xyz.chunks_exact(3).enumerate().map(|(j, p)| {
                    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], j as u32)
                }));
                let closer =
                    |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                if k < n {
                    order.select_nth_unstable_by(k - 1, closer);
                }
                order[..k].sort_unstable_by(closer);
                row.iter_mut().zip(&order).for_each(|(o, &(_, j))| *o = j);
            }
        });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_closest_points_in_order() {
        // Points on a line at 0, 1, ..., 9; queries at 2.2 and 8.9.
        let xyz: Vec<f32> = (0..10).flat_map(|i| [i as f32, 0.0, 0.0]).collect();
        let queries = [2.2, 0.0, 0.0, 8.9, 0.0, 0.0];
        let mut out = [0; 6];
        nearest_neighbours(&xyz, &queries, 3, &mut out).unwrap();
        assert_eq!(out, [2, 3, 1, 9, 8, 7]);
    }

    #[test]
    fn agrees_with_a_full_sort_on_many_queries() {
        let mut state = 3u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let xyz: Vec<f32> = (0..3 * 300).map(|_| next()).collect();
        let queries: Vec<f32> = (0..3 * 40).map(|_| next()).collect();
        let k = 32;
        let mut out = vec![0; 40 * k];
        nearest_neighbours(&xyz, &queries, k, &mut out).unwrap();
        for (q, row) in queries.chunks(3).zip(out.chunks(k)) {
            let mut all: Vec<(f64, u32)> = xyz
                .chunks(3)
                .enumerate()
                .map(|(j, p)| {
                    let d: f64 = (0..3).map(|a| f64::from(p[a] - q[a]).powi(2)).sum();
                    (d, j as u32)
                })
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0));
            let want: Vec<u32> = all[..k].iter().map(|p| p.1).collect();
            assert_eq!(row, want.as_slice());
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let xyz = [0.0; 9];
        assert!(nearest_neighbours(&xyz, &[0.0; 3], 4, &mut [0; 4]).is_err());
        assert!(nearest_neighbours(&xyz, &[0.0; 3], 0, &mut []).is_err());
        assert!(nearest_neighbours(&xyz, &[0.0; 3], 2, &mut [0; 3]).is_err());
        assert!(nearest_neighbours(&xyz, &[0.0; 2], 2, &mut [0; 2]).is_err());
    }
}

//! The one safe entry to the `gemm` crate's f32 product: strided operands as slices, every
//! extent checked against its slice before the unsafe call.

/// `dst [m, n]` (row stride `dst_rs`) `=` (or `+=` with `accumulate`) `lhs [m, k] rhs [k, n]`,
/// each operand a slice with its row and column strides (a transpose is swapped strides).
/// Panics when an operand's extent leaves its slice.
pub(crate) fn matmul(
    dst: &mut [f32],
    dst_rs: usize,
    [m, n, k]: [usize; 3],
    (lhs, lhs_rs, lhs_cs): (&[f32], usize, usize),
    (rhs, rhs_rs, rhs_cs): (&[f32], usize, usize),
    accumulate: bool,
    parallelism: gemm::Parallelism,
) {
    if m == 0 || n == 0 {
        return;
    }
    let extent = |rows: usize, rs: usize, cols: usize, cs: usize| {
        (rows.max(1) - 1) * rs + (cols.max(1) - 1) * cs + 1
    };
    assert!(
        extent(m, dst_rs, n, 1) <= dst.len()
            && (k == 0
                || (extent(m, lhs_rs, k, lhs_cs) <= lhs.len()
                    && extent(k, rhs_rs, n, rhs_cs) <= rhs.len())),
        "matmul of {m}x{k} by {k}x{n} leaves its buffers"
    );
    // SAFETY: every element the product reads or writes lies inside its slice (asserted just
    // above: the largest offset of each strided operand is below its length), and `dst` is
    // borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

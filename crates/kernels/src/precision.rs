//! The number format a kernel keeps its weights in and multiplies with.

/// Weight / multiply precision of a kernel. Accumulation is always f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// f32 weights and products: matches Burn's flex backend to rounding.
    #[default]
    F32,
    /// bf16 weights (and bf16 activations on AMX tiles, used where the CPU has them from
    /// `linear::BF16_AMX_MIN_ROWS` rows on): half the weight traffic; results differ from f32 by
    /// bf16 rounding (~3 significant digits).
    Bf16,
}

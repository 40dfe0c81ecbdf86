//! A 64-byte aligned f32 buffer: the AVX-512 kernels' full-vector loads and stores of it never
//! split a cache line (which costs up to a third of a depthwise convolution's time).

/// One cache line of floats.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// f32 values starting on a 64-byte boundary, grown (zero-filled) on demand, never shrunk; it
/// derefs to its current length (the last `slice_mut`).
#[derive(Debug, Clone, Default)]
pub struct AlignedBuf {
    lines: Vec<Line>,
    len: usize,
}

impl AlignedBuf {
    /// A buffer of `len` zeros.
    pub fn zeroed(len: usize) -> Self {
        let mut buf = Self::default();
        buf.slice_mut(len);
        buf
    }

    /// A buffer holding `values`.
    pub fn from_slice(values: &[f32]) -> Self {
        let mut buf = Self::default();
        buf.slice_mut(values.len()).copy_from_slice(values);
        buf
    }

    /// Values held.
    pub fn capacity(&self) -> usize {
        self.lines.len() * 16
    }

    /// The first `len` values (all of them zeros or earlier writes).
    pub fn slice(&self, len: usize) -> &[f32] {
        assert!(
            len <= self.capacity(),
            "AlignedBuf of {} read to {len}",
            self.capacity()
        );
        // SAFETY: `Line` is `repr(C)` around `[f32; 16]` (size 64, no padding), so the lines are
        // `capacity()` contiguous, initialized f32 values; `len` is within them.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<f32>(), len) }
    }

    /// The first `len` values, mutably, after growing the buffer with zeros if it is shorter;
    /// `len` becomes the current length.
    pub fn slice_mut(&mut self, len: usize) -> &mut [f32] {
        if len > self.capacity() {
            self.lines.resize(len.div_ceil(16), Line::default());
        }
        self.len = len;
        // SAFETY: as in `slice`, through the unique borrow of `self`.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<f32>(), len) }
    }
}

impl std::ops::Deref for AlignedBuf {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        self.slice(self.len)
    }
}

impl std::ops::DerefMut for AlignedBuf {
    fn deref_mut(&mut self) -> &mut [f32] {
        self.slice_mut(self.len)
    }
}

#[cfg(test)]
mod tests {
    use super::AlignedBuf;

    #[test]
    fn aligned_zeroed_and_grown_in_place() {
        let mut buf = AlignedBuf::zeroed(20);
        assert_eq!(buf.capacity(), 32);
        assert_eq!(buf.slice(20), &[0.0; 20][..]);
        buf.slice_mut(20)[19] = 3.0;
        let grown = buf.slice_mut(100);
        assert_eq!(grown.as_ptr() as usize % 64, 0);
        assert_eq!((grown[19], grown[99]), (3.0, 0.0));
        assert_eq!(buf.slice(3).as_ptr() as usize % 64, 0);
        assert_eq!(buf.len(), 100);
        let copy = AlignedBuf::from_slice(&[1.0, 2.0, 3.0]);
        assert_eq!(
            (&copy[..], copy.as_ptr() as usize % 64),
            (&[1.0, 2.0, 3.0][..], 0)
        );
    }
}

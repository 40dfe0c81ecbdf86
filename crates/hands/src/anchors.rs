//! SsdAnchorsCalculator for the palm model: 4 layers, strides [8, 16, 16, 16], fixed anchor size.

/// Palm model input size (square).
pub const PALM_INPUT: usize = 192;
const STRIDES: [usize; 4] = [8, 16, 16, 16];
/// Anchors per layer and cell: len(aspect_ratios = [1.0]) + 1 interpolated.
const ANCHORS_PER_LAYER: usize = 2;

/// Anchor centres (x, y), normalized; width = height = 1. Order: stride group, row, column, anchor.
pub fn palm_anchors() -> Vec<[f32; 2]> {
    let mut anchors = Vec::with_capacity(2016);
    let mut layer = 0;
    while layer < STRIDES.len() {
        let stride = STRIDES[layer];
        let same = STRIDES[layer..]
            .iter()
            .take_while(|&&s| s == stride)
            .count();
        let size = (PALM_INPUT as f32 / stride as f32).ceil() as usize;
        for y in 0..size {
            for x in 0..size {
                let centre = [
                    (x as f32 + 0.5) / size as f32,
                    (y as f32 + 0.5) / size as f32,
                ];
                anchors.extend(std::iter::repeat_n(centre, same * ANCHORS_PER_LAYER));
            }
        }
        layer += same;
    }
    anchors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_and_order_match_the_spec() {
        let a = palm_anchors();
        assert_eq!(a.len(), 2016);
        // stride 8: 24x24 x 2, row-major y then x.
        assert_eq!(a[0], [0.5 / 24.0, 0.5 / 24.0]);
        assert_eq!(a[1], a[0]);
        assert_eq!(a[2], [1.5 / 24.0, 0.5 / 24.0]);
        assert_eq!(a[2 * 24], [0.5 / 24.0, 1.5 / 24.0]);
        // stride 16: 12x12 x 6 starting at 1152.
        assert_eq!(a[1152], [0.5 / 12.0, 0.5 / 12.0]);
        assert_eq!(a[1157], a[1152]);
        assert_eq!(a[1158], [1.5 / 12.0, 0.5 / 12.0]);
        assert_eq!(a[2015], [11.5 / 12.0, 11.5 / 12.0]);
    }
}

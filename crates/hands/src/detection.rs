//! Palm detections: decoding the SSD outputs, weighted NMS and letterbox removal.

/// Number of palm keypoints (0 = wrist centre, 2 = middle-finger MCP).
pub const PALM_KEYPOINTS: usize = 7;
const NUM_COORDS: usize = 18;
const SCALE: f32 = 192.0;
const SCORE_CLIP: f32 = 100.0;
const NMS_THRESHOLD: f32 = 0.3;

/// One palm detection, normalized to the (letterboxed or original) image.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub xmin: f32,
    pub ymin: f32,
    pub width: f32,
    pub height: f32,
    pub score: f32,
    pub keypoints: [[f32; 2]; PALM_KEYPOINTS],
}

/// Axis-aligned box (xmin, ymin, xmax, ymax).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub xmin: f32,
    pub ymin: f32,
    pub xmax: f32,
    pub ymax: f32,
}

impl Bounds {
    /// From the corner and size.
    pub fn from_size(xmin: f32, ymin: f32, width: f32, height: f32) -> Bounds {
        Bounds {
            xmin,
            ymin,
            xmax: xmin + width,
            ymax: ymin + height,
        }
    }

    fn area(&self) -> f32 {
        (self.xmax - self.xmin) * (self.ymax - self.ymin)
    }

    fn empty(&self) -> bool {
        self.xmin > self.xmax || self.ymin > self.ymax
    }

    /// MediaPipe's OverlapSimilarity (intersection over union; 0 when disjoint).
    pub fn iou(&self, o: &Bounds) -> f32 {
        if self.empty()
            || o.empty()
            || o.xmax < self.xmin
            || self.xmax < o.xmin
            || o.ymax < self.ymin
            || self.ymax < o.ymin
        {
            return 0.0;
        }
        let inter = Bounds {
            xmin: self.xmin.max(o.xmin),
            ymin: self.ymin.max(o.ymin),
            xmax: self.xmax.min(o.xmax),
            ymax: self.ymax.min(o.ymax),
        }
        .area();
        let norm = self.area() + o.area() - inter;
        if norm > 0.0 { inter / norm } else { 0.0 }
    }
}

impl Detection {
    fn bounds(&self) -> Bounds {
        Bounds::from_size(self.xmin, self.ymin, self.width, self.height)
    }
}

/// TensorsToDetectionsCalculator: boxes [2016 x 18] and logits [2016] against the anchors;
/// keeps scores >= `min_score` and boxes with non-negative, non-NaN size.
pub fn decode(
    boxes: &[f32],
    logits: &[f32],
    anchors: &[[f32; 2]],
    min_score: f32,
) -> Vec<Detection> {
    let mut out = Vec::new();
    for (i, (&[ax, ay], &logit)) in anchors.iter().zip(logits).enumerate() {
        let score = 1.0 / (1.0 + (-logit.clamp(-SCORE_CLIP, SCORE_CLIP)).exp());
        if score < min_score {
            continue;
        }
        let r = &boxes[i * NUM_COORDS..(i + 1) * NUM_COORDS];
        let xc = r[0] / SCALE + ax;
        let yc = r[1] / SCALE + ay;
        let w = r[2] / SCALE;
        let h = r[3] / SCALE;
        let (xmin, ymin, xmax, ymax) = (xc - w / 2.0, yc - h / 2.0, xc + w / 2.0, yc + h / 2.0);
        let (width, height) = (xmax - xmin, ymax - ymin);
        if width < 0.0 || height < 0.0 || width.is_nan() || height.is_nan() {
            continue;
        }
        let keypoints =
            std::array::from_fn(|k| [r[4 + 2 * k] / SCALE + ax, r[5 + 2 * k] / SCALE + ay]);
        out.push(Detection {
            xmin,
            ymin,
            width,
            height,
            score,
            keypoints,
        });
    }
    out
}

/// NonMaxSuppressionCalculator, WEIGHTED, IoU > 0.3: score-weighted mean of each cluster, top score kept.
pub fn weighted_nms(mut detections: Vec<Detection>) -> Vec<Detection> {
    detections.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut remained = detections;
    let mut out = Vec::new();
    while let Some(top) = remained.first().cloned() {
        let before = remained.len();
        let top_bounds = top.bounds();
        let (candidates, rest): (Vec<_>, Vec<_>) = remained
            .into_iter()
            .partition(|d| d.bounds().iou(&top_bounds) > NMS_THRESHOLD);
        let mut weighted = top;
        if !candidates.is_empty() {
            let (mut xmin, mut ymin, mut xmax, mut ymax, mut total) =
                (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
            let mut kps = [[0.0f32; 2]; PALM_KEYPOINTS];
            for c in &candidates {
                total += c.score;
                xmin += c.xmin * c.score;
                ymin += c.ymin * c.score;
                xmax += (c.xmin + c.width) * c.score;
                ymax += (c.ymin + c.height) * c.score;
                for (acc, kp) in kps.iter_mut().zip(&c.keypoints) {
                    acc[0] += kp[0] * c.score;
                    acc[1] += kp[1] * c.score;
                }
            }
            weighted.xmin = xmin / total;
            weighted.ymin = ymin / total;
            weighted.width = xmax / total - weighted.xmin;
            weighted.height = ymax / total - weighted.ymin;
            weighted.keypoints = kps.map(|[x, y]| [x / total, y / total]);
        }
        out.push(weighted);
        if rest.len() == before {
            break;
        }
        remained = rest;
    }
    out
}

/// DetectionLetterboxRemovalCalculator with padding [left, top, right, bottom].
pub fn remove_letterbox(d: &mut Detection, pad: [f32; 4]) {
    let (lr, tb) = (pad[0] + pad[2], pad[1] + pad[3]);
    d.xmin = (d.xmin - pad[0]) / (1.0 - lr);
    d.ymin = (d.ymin - pad[1]) / (1.0 - tb);
    d.width /= 1.0 - lr;
    d.height /= 1.0 - tb;
    for kp in &mut d.keypoints {
        kp[0] = (kp[0] - pad[0]) / (1.0 - lr);
        kp[1] = (kp[1] - pad[1]) / (1.0 - tb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(xmin: f32, score: f32) -> Detection {
        Detection {
            xmin,
            ymin: 0.0,
            width: 1.0,
            height: 1.0,
            score,
            keypoints: [[xmin, 0.0]; PALM_KEYPOINTS],
        }
    }

    #[test]
    fn nms_weights_overlapping_boxes_by_score() {
        // IoU(0.0, 0.2) = 0.8/1.2 > 0.3; the box at 5.0 stands alone.
        let out = weighted_nms(vec![det(0.2, 0.6), det(5.0, 0.7), det(0.0, 0.9)]);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].score, 0.9);
        let expect = (0.0 * 0.9 + 0.2 * 0.6) / 1.5;
        assert!((out[0].xmin - expect).abs() < 1e-6);
        assert!((out[0].keypoints[3][0] - expect).abs() < 1e-6);
        assert!((out[0].width - 1.0).abs() < 1e-6);
        assert_eq!(out[1].xmin, 5.0);
    }

    #[test]
    fn decode_thresholds_and_scales_by_192() {
        let anchors = vec![[0.25, 0.5], [0.75, 0.5]];
        let mut boxes = vec![0.0; 36];
        boxes[0..4].copy_from_slice(&[19.2, -9.6, 38.4, 19.2]);
        boxes[4] = 1.92;
        let out = decode(&boxes, &[2.0, -2.0], &anchors, 0.5);
        assert_eq!(out.len(), 1);
        let d = &out[0];
        assert!((d.score - 1.0 / (1.0 + (-2.0f32).exp())).abs() < 1e-7);
        assert!((d.xmin - (0.35 - 0.1)).abs() < 1e-6 && (d.ymin - (0.45 - 0.05)).abs() < 1e-6);
        assert!((d.width - 0.2).abs() < 1e-6 && (d.height - 0.1).abs() < 1e-6);
        assert!((d.keypoints[0][0] - 0.26).abs() < 1e-6 && (d.keypoints[0][1] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn letterbox_removal_undoes_vertical_padding() {
        let mut d = det(0.5, 1.0);
        d.ymin = 0.25;
        d.height = 0.5;
        remove_letterbox(&mut d, [0.0, 0.125, 0.0, 0.125]);
        assert!((d.ymin - (0.125 / 0.75)).abs() < 1e-6 && (d.height - 0.5 / 0.75).abs() < 1e-6);
    }
}

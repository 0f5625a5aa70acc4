//! Axis-aligned boxes, IoU and class-aware non-maximum suppression.

/// A box in pixel coordinates, corners `(x1, y1)` top-left and `(x2, y2)`
/// bottom-right (exclusive), as YOLO and the detection APIs report them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BBox {
    /// Left edge.
    pub x1: f32,
    /// Top edge.
    pub y1: f32,
    /// Right edge.
    pub x2: f32,
    /// Bottom edge.
    pub y2: f32,
}

impl BBox {
    /// A box from its corners.
    pub fn new(x1: f32, y1: f32, x2: f32, y2: f32) -> Self {
        Self { x1, y1, x2, y2 }
    }

    /// A box from its top-left corner and size.
    pub fn from_xywh(x: f32, y: f32, width: f32, height: f32) -> Self {
        Self::new(x, y, x + width, y + height)
    }

    /// A box from its centre and size.
    pub fn from_center(cx: f32, cy: f32, width: f32, height: f32) -> Self {
        Self::from_xywh(cx - width / 2.0, cy - height / 2.0, width, height)
    }

    /// Width, 0 for an inverted box.
    pub fn width(&self) -> f32 {
        (self.x2 - self.x1).max(0.0)
    }

    /// Height, 0 for an inverted box.
    pub fn height(&self) -> f32 {
        (self.y2 - self.y1).max(0.0)
    }

    /// Area, 0 for an inverted or degenerate box.
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }

    /// Centre point `(x, y)`.
    pub fn center(&self) -> (f32, f32) {
        ((self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0)
    }

    /// Whether every coordinate is finite and the box has positive area.
    pub fn is_valid(&self) -> bool {
        [self.x1, self.y1, self.x2, self.y2].iter().all(|v| v.is_finite()) && self.area() > 0.0
    }

    /// The overlap of two boxes, or `None` when they do not overlap.
    pub fn intersection(&self, other: &BBox) -> Option<BBox> {
        let inter = BBox::new(
            self.x1.max(other.x1),
            self.y1.max(other.y1),
            self.x2.min(other.x2),
            self.y2.min(other.y2),
        );
        (inter.area() > 0.0).then_some(inter)
    }

    /// Intersection over union, in `[0, 1]`; 0 when either box is empty.
    pub fn iou(&self, other: &BBox) -> f32 {
        let inter = self.intersection(other).map_or(0.0, |b| b.area());
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }

    /// This box clipped to `[0, width] x [0, height]`.
    pub fn clip(&self, width: f32, height: f32) -> BBox {
        BBox::new(
            self.x1.clamp(0.0, width),
            self.y1.clamp(0.0, height),
            self.x2.clamp(0.0, width),
            self.y2.clamp(0.0, height),
        )
    }
}

/// A scored, classed box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Where.
    pub bbox: BBox,
    /// Confidence; higher is better.
    pub score: f32,
    /// Class index.
    pub class: usize,
}

/// Greedy non-maximum suppression within each class: keeps the highest
/// scored box and drops every later box of the same class whose IoU with a
/// kept one exceeds `iou_threshold`. Returns the kept indices, best first.
/// NaN scores sort last.
pub fn nms(detections: &[Detection], iou_threshold: f32) -> Vec<usize> {
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by(|&a, &b| descending(detections[a].score, detections[b].score));
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        let candidate = &detections[i];
        let suppressed = kept.iter().any(|&k| {
            let other = &detections[k];
            other.class == candidate.class && other.bbox.iou(&candidate.bbox) > iou_threshold
        });
        if !suppressed {
            kept.push(i);
        }
    }
    kept
}

/// Orders scores from high to low, with NaN after everything else.
pub(crate) fn descending(a: f32, b: f32) -> std::cmp::Ordering {
    descending_f64(f64::from(a), f64::from(b))
}

/// [`descending`] for `f64`.
pub(crate) fn descending_f64(a: f64, b: f64) -> std::cmp::Ordering {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => std::cmp::Ordering::Equal,
        (true, false) => std::cmp::Ordering::Greater,
        (false, true) => std::cmp::Ordering::Less,
        (false, false) => b.total_cmp(&a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: f32, y: f32, score: f32, class: usize) -> Detection {
        Detection { bbox: BBox::from_xywh(x, y, 10.0, 10.0), score, class }
    }

    #[test]
    fn iou_of_hand_worked_boxes() {
        let a = BBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BBox::new(5.0, 0.0, 15.0, 10.0);
        // overlap 5x10 = 50, union 100 + 100 - 50 = 150.
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-6);
        assert_eq!(a.iou(&a), 1.0);
        assert_eq!(a.iou(&BBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert_eq!(a.iou(&BBox::new(3.0, 3.0, 3.0, 9.0)), 0.0);
    }

    #[test]
    fn nms_suppresses_within_class_only() {
        let dets =
            [det(0.0, 0.0, 0.9, 0), det(1.0, 1.0, 0.8, 0), det(1.0, 1.0, 0.7, 1), det(50.0, 0.0, 0.6, 0)];
        assert_eq!(nms(&dets, 0.5), vec![0, 2, 3]);
        // With a threshold above their IoU (81/119 ≈ 0.68) both survive.
        assert_eq!(nms(&dets, 0.7), vec![0, 1, 2, 3]);
    }

    #[test]
    fn nms_puts_nan_last_and_keeps_it() {
        let dets = [det(0.0, 0.0, f32::NAN, 0), det(100.0, 0.0, 0.1, 0)];
        assert_eq!(nms(&dets, 0.5), vec![1, 0]);
    }

    #[test]
    fn validity_and_clip() {
        assert!(!BBox::new(0.0, 0.0, f32::NAN, 1.0).is_valid());
        assert!(!BBox::new(2.0, 0.0, 1.0, 1.0).is_valid());
        let c = BBox::new(-5.0, -5.0, 700.0, 10.0).clip(640.0, 480.0);
        assert_eq!(c, BBox::new(0.0, 0.0, 640.0, 10.0));
    }
}

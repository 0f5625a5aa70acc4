//! PASCAL VOC average precision: all-point interpolation at an IoU threshold.
//!
//! Detections of every image are ranked together by score. Each one, in that
//! order, is a true positive when its best-overlapping ground-truth box in the
//! same image has IoU above the threshold and is not yet matched; otherwise it
//! is a false positive (a miss or a duplicate). AP is the area under the
//! precision–recall curve after making precision monotone, as in the VOC
//! devkit since 2010.

use crate::boxes::{descending, BBox};

/// One image's detections (box, score) and its ground-truth boxes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageResult {
    /// Predicted boxes with their scores.
    pub detections: Vec<(BBox, f32)>,
    /// True object boxes.
    pub ground_truth: Vec<BBox>,
}

/// The precision–recall curve and its average precision.
#[derive(Debug, Clone, PartialEq)]
pub struct PrCurve {
    /// All-point-interpolated average precision, in `[0, 1]`.
    pub ap: f64,
    /// Precision after each ranked detection.
    pub precision: Vec<f64>,
    /// Recall after each ranked detection.
    pub recall: Vec<f64>,
    /// Score of each ranked detection (the threshold that point stands for).
    pub scores: Vec<f32>,
    /// Number of ground-truth boxes.
    pub ground_truth: usize,
    /// Number of true positives over all detections.
    pub true_positives: usize,
}

/// VOC average precision over `images` at `iou_threshold` (0.5 for VOC).
/// `None` when there is no ground truth at all, where AP is undefined.
/// Detections with a NaN score rank last.
pub fn average_precision(images: &[ImageResult], iou_threshold: f32) -> Option<PrCurve> {
    let ground_truth: usize = images.iter().map(|i| i.ground_truth.len()).sum();
    if ground_truth == 0 {
        return None;
    }
    let mut ranked: Vec<(usize, BBox, f32)> = images
        .iter()
        .enumerate()
        .flat_map(|(i, img)| img.detections.iter().map(move |&(b, s)| (i, b, s)))
        .collect();
    ranked.sort_by(|a, b| descending(a.2, b.2));
    let mut matched: Vec<Vec<bool>> = images.iter().map(|i| vec![false; i.ground_truth.len()]).collect();
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut curve = PrCurve {
        ap: 0.0,
        precision: Vec::with_capacity(ranked.len()),
        recall: Vec::with_capacity(ranked.len()),
        scores: Vec::with_capacity(ranked.len()),
        ground_truth,
        true_positives: 0,
    };
    for (image, bbox, score) in ranked {
        match best_overlap(&images[image].ground_truth, &bbox) {
            Some((g, iou)) if iou > iou_threshold && !matched[image][g] => {
                matched[image][g] = true;
                tp += 1;
            }
            _ => fp += 1,
        }
        curve.precision.push(tp as f64 / (tp + fp) as f64);
        curve.recall.push(tp as f64 / ground_truth as f64);
        curve.scores.push(score);
    }
    curve.true_positives = tp;
    curve.ap = interpolated_area(&curve.recall, &curve.precision);
    Some(curve)
}

/// The highest AP that any scoring of `images`' detections could reach: the
/// share of ground-truth boxes that are the best-overlapping box (IoU above
/// `iou_threshold`) of at least one detection. Ranking one such detection per
/// box first gives precision 1 up to that recall; no ranking recalls a box
/// that no detection matches. So a re-scorer of fixed proposals (the
/// hybrid) can never beat it. `None` without ground truth.
pub fn ap_ceiling(images: &[ImageResult], iou_threshold: f32) -> Option<f64> {
    let ground_truth: usize = images.iter().map(|i| i.ground_truth.len()).sum();
    if ground_truth == 0 {
        return None;
    }
    let reachable: usize =
        images.iter().map(|img| img.reached_ground_truth(iou_threshold).iter().filter(|&&r| r).count()).sum();
    Some(reachable as f64 / ground_truth as f64)
}

impl ImageResult {
    /// For each ground-truth box, whether it is the best-overlapping box
    /// (IoU above `iou_threshold`) of at least one detection: the boxes some
    /// re-scoring of these detections can recall ([`ap_ceiling`]).
    pub fn reached_ground_truth(&self, iou_threshold: f32) -> Vec<bool> {
        let mut reached = vec![false; self.ground_truth.len()];
        for (bbox, _) in &self.detections {
            if let Some((g, _)) =
                best_overlap(&self.ground_truth, bbox).filter(|&(_, iou)| iou > iou_threshold)
            {
                reached[g] = true;
            }
        }
        reached
    }
}

/// The ground-truth box `bbox` overlaps best, as `(index, IoU)`: the one a
/// detection is matched against. `None` without ground truth.
fn best_overlap(ground_truth: &[BBox], bbox: &BBox) -> Option<(usize, f32)> {
    ground_truth.iter().enumerate().map(|(g, gt)| (g, bbox.iou(gt))).max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Area under the all-point-interpolated precision envelope.
fn interpolated_area(recall: &[f64], precision: &[f64]) -> f64 {
    let mut mrec = Vec::with_capacity(recall.len() + 2);
    mrec.push(0.0);
    mrec.extend_from_slice(recall);
    mrec.push(1.0);
    let mut mpre = Vec::with_capacity(precision.len() + 2);
    mpre.push(0.0);
    mpre.extend_from_slice(precision);
    mpre.push(0.0);
    for i in (0..mpre.len() - 1).rev() {
        mpre[i] = mpre[i].max(mpre[i + 1]);
    }
    (0..mrec.len() - 1)
        .filter(|&i| mrec[i + 1] != mrec[i])
        .map(|i| (mrec[i + 1] - mrec[i]) * mpre[i + 1])
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f32) -> BBox {
        BBox::from_xywh(x, 0.0, 10.0, 10.0)
    }

    #[test]
    fn hand_worked_tp_fp_tp() {
        // Ranked: TP (0.9), FP (0.8), TP (0.7) against 2 objects.
        // recall .5 .5 1, precision 1 .5 .667 -> envelope 1 .667 .667
        // AP = .5 * 1 + .5 * 2/3 = 5/6.
        let img = ImageResult {
            detections: vec![(square(0.0), 0.9), (square(100.0), 0.8), (square(50.0), 0.7)],
            ground_truth: vec![square(0.0), square(50.0)],
        };
        let curve = average_precision(&[img], 0.5).expect("has ground truth");
        assert!((curve.ap - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(curve.recall, vec![0.5, 0.5, 1.0]);
        assert!((curve.precision[2] - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(curve.true_positives, 2);
    }

    #[test]
    fn duplicates_and_low_overlap_are_false_positives() {
        // The duplicate (0.8) and the 0.4-IoU box (0.7) are both FP:
        // recall .5 .5 .5, precision 1 .5 .33 -> AP = 0.5.
        let img = ImageResult {
            detections: vec![
                (square(0.0), 0.9),
                (square(1.0), 0.8),
                (BBox::from_xywh(50.0, 0.0, 10.0, 4.0), 0.7),
            ],
            ground_truth: vec![square(0.0), square(50.0)],
        };
        let curve = average_precision(&[img], 0.5).expect("has ground truth");
        assert!((curve.ap - 0.5).abs() < 1e-12);
        assert_eq!(curve.true_positives, 1);
    }

    #[test]
    fn ranks_across_images_and_handles_edge_cases() {
        // Image A's FP outranks image B's TP: precision .0 .5, recall 0 .5 ... AP over 2 objects.
        let a = ImageResult { detections: vec![(square(200.0), 0.95)], ground_truth: vec![square(0.0)] };
        let b = ImageResult { detections: vec![(square(0.0), 0.6)], ground_truth: vec![square(0.0)] };
        let curve = average_precision(&[a, b], 0.5).expect("has ground truth");
        // recall 0, .5; precision 0, .5 -> AP = .5 * .5 = .25
        assert!((curve.ap - 0.25).abs() < 1e-12);
        assert!(average_precision(&[ImageResult::default()], 0.5).is_none());
        let missed = ImageResult { detections: vec![], ground_truth: vec![square(0.0)] };
        assert_eq!(average_precision(&[missed], 0.5).map(|c| c.ap), Some(0.0));
        let perfect = ImageResult { detections: vec![(square(0.0), 0.5)], ground_truth: vec![square(0.0)] };
        assert_eq!(average_precision(&[perfect], 0.5).map(|c| c.ap), Some(1.0));
    }

    #[test]
    fn ceiling_counts_boxes_some_detection_matches_best() {
        // Three objects: one matched twice, one only by a box whose best
        // overlap is an already-counted object, one not at all.
        let img = ImageResult {
            detections: vec![(square(0.0), 0.1), (square(1.0), 0.9), (square(100.0), 0.5)],
            ground_truth: vec![square(0.0), square(4.0), square(50.0)],
        };
        // square(1.0): IoU with square(0.0) = 9/11, with square(4.0) = 7/13;
        // both boxes' best is object 0, so only object 0 (and square(100.0)
        // nothing) is reachable: 1 of 3.
        let ceiling = ap_ceiling(std::slice::from_ref(&img), 0.5).expect("has ground truth");
        assert!((ceiling - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(img.reached_ground_truth(0.5), [true, false, false]);
        // The ceiling bounds the AP of this scoring and of the perfect one.
        let ap = average_precision(std::slice::from_ref(&img), 0.5).expect("has ground truth").ap;
        assert!(ap <= ceiling + 1e-12);
        let moved = ImageResult { detections: vec![(square(4.0), 0.2)], ..img.clone() };
        let both = ap_ceiling(&[img, moved], 0.5).expect("has ground truth");
        assert!((both - 2.0 / 6.0).abs() < 1e-12, "pooled over images: {both}");
        assert!(ap_ceiling(&[ImageResult::default()], 0.5).is_none());
    }
}

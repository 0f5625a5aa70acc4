//! Detections from a score map: local maxima above a threshold, with
//! non-maximum suppression by template-sized windows, best first.

use crate::boxes::{descending, BBox};
use crate::zncc::ScoreMap;

/// One peak of a score map: the template's top-left corner and its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Left edge of the template.
    pub x: usize,
    /// Top edge of the template.
    pub y: usize,
    /// ZNCC score.
    pub score: f32,
}

impl Peak {
    /// The template's box in frame pixels.
    pub fn bbox(&self, template_width: usize, template_height: usize) -> BBox {
        BBox::from_xywh(self.x as f32, self.y as f32, template_width as f32, template_height as f32)
    }

    /// The template's centre in frame pixels (the grasp point).
    pub fn center(&self, template_width: usize, template_height: usize) -> (f32, f32) {
        self.bbox(template_width, template_height).center()
    }
}

/// How peaks are found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakParams {
    /// Lowest score that counts (the paper's 0.68 for full-frame matching).
    pub threshold: f32,
    /// Suppression window `(width, height)`: a kept peak suppresses every
    /// weaker one whose position differs by less than half of it on both
    /// axes. Use the template size.
    pub window: (usize, usize),
    /// At most this many peaks.
    pub max_peaks: usize,
}

impl PeakParams {
    /// The paper's threshold with a template-sized window.
    pub fn for_template(template_width: usize, template_height: usize) -> Self {
        Self { threshold: 0.68, window: (template_width, template_height), max_peaks: 256 }
    }
}

fn is_local_max(map: &ScoreMap, x: usize, y: usize, score: f32) -> bool {
    let (w, h) = (map.width(), map.height());
    for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
        for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
            let neighbour = map.scores()[ny * w + nx];
            // Ties go to the earlier position in raster order.
            let earlier = (ny, nx) < (y, x);
            if neighbour > score || (earlier && neighbour == score) {
                return false;
            }
        }
    }
    true
}

/// Peaks of `map` at or above the threshold, best first, at most `max_peaks`.
pub fn find_peaks(map: &ScoreMap, params: &PeakParams) -> Vec<Peak> {
    let mut candidates: Vec<Peak> = Vec::new();
    for y in 0..map.height() {
        for x in 0..map.width() {
            let score = map.scores()[y * map.width() + x];
            if score >= params.threshold && is_local_max(map, x, y, score) {
                candidates.push(Peak { x, y, score });
            }
        }
    }
    candidates.sort_by(|a, b| descending(a.score, b.score).then((a.y, a.x).cmp(&(b.y, b.x))));
    let (half_w, half_h) = (params.window.0 as f32 / 2.0, params.window.1 as f32 / 2.0);
    let mut kept: Vec<Peak> = Vec::new();
    for c in candidates {
        if kept.len() >= params.max_peaks {
            break;
        }
        let near = kept
            .iter()
            .any(|k| (k.x as f32 - c.x as f32).abs() < half_w && (k.y as f32 - c.y as f32).abs() < half_h);
        if !near {
            kept.push(c);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map_with(width: usize, height: usize, spots: &[(usize, usize, f32)]) -> ScoreMap {
        let mut data = vec![0.0; width * height];
        for &(x, y, s) in spots {
            data[y * width + x] = s;
        }
        ScoreMap::new(width, height, data).expect("valid map")
    }

    #[test]
    fn finds_separate_peaks_best_first() {
        let map = map_with(100, 50, &[(10, 10, 0.8), (60, 10, 0.95), (30, 40, 0.5)]);
        let peaks = find_peaks(&map, &PeakParams { threshold: 0.68, window: (20, 20), max_peaks: 10 });
        assert_eq!(peaks.len(), 2);
        assert_eq!((peaks[0].x, peaks[0].y), (60, 10));
        assert_eq!((peaks[1].x, peaks[1].y), (10, 10));
    }

    #[test]
    fn suppresses_within_half_window() {
        let map = map_with(100, 50, &[(10, 10, 0.9), (18, 12, 0.85), (31, 10, 0.8)]);
        let peaks = find_peaks(&map, &PeakParams { threshold: 0.5, window: (20, 20), max_peaks: 10 });
        let at: Vec<_> = peaks.iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(at, vec![(10, 10), (31, 10)]);
    }

    #[test]
    fn plateau_yields_one_peak_and_cap_applies() {
        let map = map_with(10, 10, &[(4, 4, 0.9), (5, 4, 0.9)]);
        let peaks = find_peaks(&map, &PeakParams { threshold: 0.5, window: (1, 1), max_peaks: 10 });
        assert_eq!(peaks.len(), 1);
        let many = map_with(100, 1, &[(0, 0, 0.9), (50, 0, 0.8), (99, 0, 0.7)]);
        let capped = find_peaks(&many, &PeakParams { threshold: 0.5, window: (4, 1), max_peaks: 2 });
        assert_eq!(capped.len(), 2);
    }

    #[test]
    fn peak_box_and_center() {
        let p = Peak { x: 10, y: 20, score: 0.9 };
        assert_eq!(p.center(64, 64), (42.0, 52.0));
        assert_eq!(p.bbox(64, 64), BBox::new(10.0, 20.0, 74.0, 84.0));
    }
}

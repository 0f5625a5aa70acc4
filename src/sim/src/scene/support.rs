//! How a dropped part comes to rest: what supports it, how it leans and
//! how it slides off slopes steeper than the angle of repose.

use super::{keep_within, support_height};
use crate::parts::{Part, PartKind};

/// Steepest slope a part stays on when it moves in a running bin, radians
/// (30°: steel on steel, μ ≈ 0.6).
pub const REPOSE_ANGLE: f64 = 0.52;

/// Where a part of `kind` dropped at `(x, y)` comes to rest: while the
/// slope under it (the rim's rise over its span) is steeper than
/// [`REPOSE_ANGLE`], it moves one rim radius downhill, kept 9 mm inside the
/// `bin` (w, h in mm); at most 12 moves.
pub(super) fn slide_to_rest(
    placed: &[Part],
    kind: PartKind,
    x: f64,
    y: f64,
    yaw: f64,
    bin: (f64, f64),
) -> (f64, f64) {
    let reach = kind.bounding_radius() * 0.8;
    let (mut x, mut y) = (x, y);
    for _ in 0..12 {
        let support = Support::under(placed, kind, x, y, yaw);
        let Some(lean) = support.lean else { break };
        if support.slope(kind) <= REPOSE_ANGLE {
            break;
        }
        let nx = keep_within(x + reach * lean.cos(), 9.0, bin.0 - 9.0);
        let ny = keep_within(y + reach * lean.sin(), 9.0, bin.1 - 9.0);
        if (nx - x).hypot(ny - y) < 1e-6 {
            break; // against the wall
        }
        (x, y) = (nx, ny);
    }
    (x, y)
}

/// How far above its rest a part may lie before it counts as unsupported, mm.
pub const SETTLE_TOLERANCE_MM: f64 = 0.5;

/// Half the height of a part of `kind` tilted by `tilt` (its centre above its lowest point).
pub(super) fn half_height(kind: PartKind, tilt: f64) -> f64 {
    kind.thickness() / 2.0 * tilt.cos() + kind.bounding_radius() * 0.9 * tilt.sin().abs()
}

/// What a part dropped at a place rests on.
pub(super) struct Support {
    /// Height of its lowest point.
    pub(super) base: f64,
    /// Height between the highest and the lowest point under its rim.
    pub(super) rise: f64,
    /// Direction from the rim's high point towards its low point, when they differ.
    pub(super) lean: Option<f64>,
}

impl Support {
    /// The slope under a part of `kind`: the rim's rise over its span, radians.
    pub(super) fn slope(&self, kind: PartKind) -> f64 {
        (self.rise / (2.0 * kind.bounding_radius() * 0.8)).atan()
    }

    /// Samples `placed` under the centre and six rim points (at `yaw`) of a
    /// part of `kind` at `(x, y)`.
    pub(super) fn under(placed: &[Part], kind: PartKind, x: f64, y: f64, yaw: f64) -> Support {
        let reach = kind.bounding_radius() * 0.8;
        let rim: Vec<(f64, f64)> = (0..6)
            .map(|k| {
                let a = yaw + f64::from(k) * std::f64::consts::FRAC_PI_3;
                (x + reach * a.cos(), y + reach * a.sin())
            })
            .collect();
        let heights: Vec<f64> = rim.iter().map(|&(px, py)| support_height(placed, px, py)).collect();
        let centre = support_height(placed, x, y);
        let (high, low) = heights.iter().enumerate().fold((0, 0), |(hi, lo), (i, &h)| {
            (if h > heights[hi] { i } else { hi }, if h < heights[lo] { i } else { lo })
        });
        let rise = heights[high] - heights[low];
        let (hx, hy) = rim[high];
        let (lx, ly) = rim[low];
        Support {
            base: centre.max((heights[high] + heights[low]) / 2.0),
            rise,
            lean: (rise > 1e-6).then(|| (ly - hy).atan2(lx - hx)),
        }
    }
}

//! The bin floor's draw: a family, then its colours, feature size,
//! relief and gloss from that family's ranges.

use rand::Rng;

use super::draws::{grey, log_uniform, scale, tinted};
use super::*;

/// A floor from the families of `style` (the training families for
/// [`Style::Paper`] and [`Style::Randomized`]).
pub(super) fn draw_floor(style: Style, rng: &mut impl Rng) -> Floor {
    let families: &[FloorFamily] = match style {
        Style::HeldOut => &FloorFamily::HELD_OUT,
        Style::HeldOutFifth => &FloorFamily::HELD_OUT_FIFTH,
        Style::Paper | Style::Randomized => &FloorFamily::TRAINING,
    };
    let family = families[rng.random_range(0..families.len())];
    let angle = rng.random_range(0.0..std::f64::consts::PI);
    let seed = rng.random();
    let base = Floor {
        family,
        color: [0.1; 3],
        accent: [0.05; 3],
        scale_mm: 2.0,
        bump: 0.3,
        f0: 0.04,
        roughness: 0.6,
        angle,
        seed,
    };
    match family {
        FloorFamily::Foam => {
            let v = log_uniform(rng, 0.02, 0.25);
            let c = hsv(rng.random_range(0.0..360.0), rng.random_range(0.0..0.35), v);
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.4..0.8)),
                scale_mm: rng.random_range(0.8..4.0),
                bump: rng.random_range(0.2..0.9),
                roughness: 0.8,
                ..base
            }
        }
        FloorFamily::Cardboard => {
            let c =
                hsv(rng.random_range(22.0..42.0), rng.random_range(0.35..0.65), rng.random_range(0.2..0.55));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.6..0.9)),
                scale_mm: rng.random_range(4.0..12.0),
                bump: rng.random_range(0.02..0.15),
                roughness: 0.7,
                ..base
            }
        }
        FloorFamily::SteelTray => Floor {
            color: grey(rng, 0.05, 0.25, 0.04),
            accent: tinted(rng, 0.1, 0.02),
            scale_mm: rng.random_range(0.3..1.5),
            bump: rng.random_range(0.02..0.12),
            f0: rng.random_range(0.3..0.7),
            roughness: rng.random_range(0.12..0.5),
            ..base
        },
        FloorFamily::Wood => {
            let c =
                hsv(rng.random_range(20.0..45.0), rng.random_range(0.3..0.7), rng.random_range(0.15..0.6));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.4..0.75)),
                scale_mm: rng.random_range(2.0..8.0),
                bump: rng.random_range(0.01..0.08),
                f0: 0.04,
                roughness: rng.random_range(0.3..0.7),
                ..base
            }
        }
        FloorFamily::PlasticBin => {
            let hue = [215.0, 0.0, 120.0, 50.0, 30.0, 200.0][rng.random_range(0..6)]
                + rng.random_range(-12.0..12.0);
            let (s, v) = match rng.random_range(0..4) {
                0 => (rng.random_range(0.0..0.1), rng.random_range(0.02..0.6)), // black, grey, white
                _ => (rng.random_range(0.4..0.9), rng.random_range(0.08..0.5)),
            };
            let c = hsv(hue, s, v);
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.85..0.97)),
                scale_mm: rng.random_range(0.3..1.2),
                bump: rng.random_range(0.05..0.3),
                f0: 0.045,
                roughness: rng.random_range(0.2..0.55),
                ..base
            }
        }
        FloorFamily::PerforatedSteel => Floor {
            color: grey(rng, 0.12, 0.3, 0.03),
            accent: grey(rng, 0.005, 0.3, 0.05),
            scale_mm: rng.random_range(3.0..10.0),
            bump: 0.05,
            f0: rng.random_range(0.3..0.65),
            roughness: rng.random_range(0.15..0.5),
            ..base
        },
        FloorFamily::Terrazzo => {
            let c =
                hsv(rng.random_range(0.0..360.0), rng.random_range(0.0..0.25), rng.random_range(0.12..0.75));
            Floor {
                color: c,
                accent: hsv(
                    rng.random_range(0.0..360.0),
                    rng.random_range(0.0..0.5),
                    rng.random_range(0.02..0.8),
                ),
                scale_mm: rng.random_range(0.8..4.0),
                bump: 0.02,
                f0: 0.05,
                roughness: rng.random_range(0.15..0.45),
                ..base
            }
        }
        FloorFamily::TreadPlate => Floor {
            color: grey(rng, 0.25, 0.45, 0.02),
            accent: tinted(rng, 0.3, 0.02),
            scale_mm: rng.random_range(8.0..14.0),
            bump: rng.random_range(0.6..1.0),
            f0: rng.random_range(0.55..0.8),
            roughness: rng.random_range(0.2..0.4),
            ..base
        },
        FloorFamily::Felt => {
            let c =
                hsv(rng.random_range(0.0..360.0), rng.random_range(0.0..0.12), rng.random_range(0.3..0.6));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.75..0.92)),
                scale_mm: rng.random_range(0.4..1.2),
                bump: rng.random_range(0.1..0.4),
                f0: 0.03,
                roughness: 0.95,
                ..base
            }
        }
        FloorFamily::PaintedSteel => {
            // Safety yellow, orange or green enamel, chipped to the steel.
            let hue = [52.0, 28.0, 135.0][rng.random_range(0..3)] + rng.random_range(-6.0..6.0);
            Floor {
                color: hsv(hue, rng.random_range(0.7..0.95), rng.random_range(0.35..0.7)),
                accent: grey(rng, 0.15, 0.3, 0.03),
                scale_mm: rng.random_range(6.0..20.0),
                bump: rng.random_range(0.02..0.08),
                f0: 0.05,
                roughness: rng.random_range(0.12..0.3),
                ..base
            }
        }
        FloorFamily::RubberStuds => Floor {
            color: grey(rng, 0.02, 0.12, 0.08),
            accent: grey(rng, 0.02, 0.12, 0.08),
            scale_mm: rng.random_range(6.0..12.0),
            bump: rng.random_range(0.6..1.0),
            f0: 0.04,
            roughness: rng.random_range(0.5..0.8),
            ..base
        },
        FloorFamily::WovenBelt => {
            let c =
                hsv(rng.random_range(0.0..360.0), rng.random_range(0.05..0.5), rng.random_range(0.08..0.5));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.5..0.8)),
                scale_mm: rng.random_range(2.0..4.5),
                bump: rng.random_range(0.3..0.7),
                f0: 0.04,
                roughness: 0.8,
                ..base
            }
        }
        FloorFamily::Spangle => Floor {
            color: grey(rng, 0.12, 0.28, 0.02),
            accent: grey(rng, 0.05, 0.15, 0.02),
            // The crystals' size.
            scale_mm: rng.random_range(6.0..18.0),
            bump: rng.random_range(0.05..0.15),
            f0: rng.random_range(0.3..0.5),
            roughness: rng.random_range(0.15..0.35),
            ..base
        },
        FloorFamily::Concrete => Floor {
            color: grey(rng, 0.25, 0.5, 0.04),
            accent: grey(rng, 0.04, 0.14, 0.05),
            // The oil stains' size.
            scale_mm: rng.random_range(20.0..60.0),
            bump: rng.random_range(0.2..0.5),
            f0: 0.03,
            roughness: 0.85,
            ..base
        },
        FloorFamily::CuttingMat => {
            let hue = [150.0, 210.0, 0.0][rng.random_range(0..3)];
            let c = hsv(
                hue + rng.random_range(-10.0..10.0),
                rng.random_range(0.1..0.6),
                rng.random_range(0.06..0.25),
            );
            Floor {
                color: c,
                accent: hsv(
                    rng.random_range(40.0..70.0),
                    rng.random_range(0.0..0.4),
                    rng.random_range(0.5..0.8),
                ),
                // The grid's pitch: the printed 10 mm squares.
                scale_mm: 10.0,
                bump: rng.random_range(0.02..0.08),
                f0: 0.045,
                roughness: rng.random_range(0.35..0.6),
                ..base
            }
        }
    }
}

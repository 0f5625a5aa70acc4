//! The parts in the bin and exact ray casting against them.
//!
//! Each part is a solid in its local frame (axis +z, centred at the origin):
//! a hex nut is a hexagonal prism minus a round through-hole; a coin is a
//! disc; a washer is a thin ring. A ray is clipped against every bounding
//! half-space (slab method) and the hole's cylinder is subtracted, so
//! occlusion and the background seen through a hole come out exactly.

use crate::geometry::{Pose, Vec3};

/// What a part is, with its dimensions in millimetres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PartKind {
    /// A hex nut: across-flats width, thickness, hole diameter.
    HexNut {
        /// Distance between opposite flats.
        across_flats: f64,
        /// Height of the prism.
        thickness: f64,
        /// Diameter of the through-hole.
        hole: f64,
    },
    /// A coin (like a 100-yen coin): diameter and thickness.
    Coin {
        /// Diameter.
        diameter: f64,
        /// Thickness.
        thickness: f64,
    },
    /// A flat washer: outer and inner diameter, thickness.
    Washer {
        /// Outer diameter.
        outer: f64,
        /// Inner (hole) diameter.
        inner: f64,
        /// Thickness.
        thickness: f64,
    },
}

/// The class of a part as the detector and the truth files name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PartClass {
    /// The target object.
    Nut,
    /// A look-alike distractor.
    Coin,
    /// A look-alike distractor.
    Washer,
}

impl PartClass {
    /// Lower-case name, as used in truth files.
    pub fn name(self) -> &'static str {
        match self {
            PartClass::Nut => "nut",
            PartClass::Coin => "coin",
            PartClass::Washer => "washer",
        }
    }
}

impl PartKind {
    /// An M8 hex nut: 13 mm across flats, 6.5 mm thick, 6.8 mm hole.
    pub const M8_NUT: PartKind = PartKind::HexNut { across_flats: 13.0, thickness: 6.5, hole: 6.8 };
    /// A 100-yen coin: 22.6 mm across, 1.7 mm thick.
    pub const YEN_100: PartKind = PartKind::Coin { diameter: 22.6, thickness: 1.7 };
    /// An M8 flat washer: 16 mm outer, 8.4 mm inner, 1.6 mm thick.
    pub const M8_WASHER: PartKind = PartKind::Washer { outer: 16.0, inner: 8.4, thickness: 1.6 };

    /// The part's class.
    pub fn class(&self) -> PartClass {
        match self {
            PartKind::HexNut { .. } => PartClass::Nut,
            PartKind::Coin { .. } => PartClass::Coin,
            PartKind::Washer { .. } => PartClass::Washer,
        }
    }

    /// Thickness along the axis.
    pub fn thickness(&self) -> f64 {
        match *self {
            PartKind::HexNut { thickness, .. }
            | PartKind::Coin { thickness, .. }
            | PartKind::Washer { thickness, .. } => thickness,
        }
    }

    /// Radius of a sphere around the centre that holds the whole part.
    pub fn bounding_radius(&self) -> f64 {
        let planar = match *self {
            PartKind::HexNut { across_flats, .. } => across_flats / 3f64.sqrt(),
            PartKind::Coin { diameter, .. } => diameter / 2.0,
            PartKind::Washer { outer, .. } => outer / 2.0,
        };
        planar.hypot(self.thickness() / 2.0)
    }
}

/// Which surface a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// One of the two flat faces (local ±z).
    Face,
    /// The outer side (a flat of the hexagon, or a disc's rim).
    Side,
    /// The wall of the hole.
    HoleWall,
}

/// Where a downward ray meets a part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Height of the hit point, world millimetres.
    pub z: f64,
    /// Outward surface normal, world coordinates.
    pub normal: Vec3,
    /// The surface hit.
    pub surface: Surface,
    /// The hit point in the part's local frame.
    pub local: Vec3,
}

/// Where a ray in any direction meets a part ([`Part::cast`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the ray from its origin, mm.
    pub t: f64,
    /// Outward surface normal, world coordinates.
    pub normal: Vec3,
    /// The surface hit.
    pub surface: Surface,
    /// The hit point in the part's local frame.
    pub local: Vec3,
}

/// A part placed in the bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// What it is.
    pub kind: PartKind,
    /// Where it is.
    pub pose: Pose,
}

/// The ray parameter interval inside a set of half-spaces, and the normal
/// of the constraint that bounds it on entry.
struct Interval {
    enter: f64,
    exit: f64,
    normal: Vec3,
    surface: Surface,
}

impl Interval {
    fn clip(&mut self, normal: Vec3, offset: f64, origin: Vec3, dir: Vec3, surface: Surface) {
        // Inside: normal · (origin + t·dir) <= offset.
        let (nd, no) = (normal.dot(dir), normal.dot(origin));
        if nd.abs() < 1e-12 {
            if no > offset {
                self.exit = f64::NEG_INFINITY;
            }
            return;
        }
        let t = (offset - no) / nd;
        if nd < 0.0 {
            if t > self.enter {
                self.enter = t;
                self.normal = normal;
                self.surface = surface;
            }
        } else {
            self.exit = self.exit.min(t);
        }
    }
}

/// The parameter interval where the ray is inside the infinite cylinder
/// `x² + y² < radius²` (local frame), if any.
fn cylinder(origin: Vec3, dir: Vec3, radius: f64) -> Option<(f64, f64)> {
    let a = dir.x * dir.x + dir.y * dir.y;
    let b = 2.0 * (origin.x * dir.x + origin.y * dir.y);
    let c = origin.x * origin.x + origin.y * origin.y - radius * radius;
    if a < 1e-12 {
        return (c < 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let disc = b * b - 4.0 * a * c;
    if disc <= 0.0 {
        return None;
    }
    let root = disc.sqrt();
    Some(((-b - root) / (2.0 * a), (-b + root) / (2.0 * a)))
}

impl Part {
    /// The pixel window `(x0..x1, y0..y1)` of a `width x height` image at
    /// `ppm` pixels per millimetre that holds everything of this part seen
    /// from above (its bounding sphere, plus a pixel), clipped to the image.
    pub fn pixel_window(
        &self,
        ppm: f64,
        width: usize,
        height: usize,
    ) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let r = self.kind.bounding_radius() * ppm + 1.0;
        let (cx, cy) = (self.pose.position.x * ppm, self.pose.position.y * ppm);
        let span = |c: f64, limit: usize| {
            ((c - r).floor().max(0.0) as usize).min(limit)..((c + r).ceil().max(0.0) as usize).min(limit)
        };
        (span(cx, width), span(cy, height))
    }

    /// Where a ray going straight down through world `(x, y)` first meets
    /// this part, or `None`.
    pub fn hit_from_above(&self, x: f64, y: f64) -> Option<Hit> {
        let start = self.pose.position.z + self.kind.bounding_radius() + 1.0;
        let hit = self.cast(Vec3::new(x, y, start), Vec3::new(0.0, 0.0, -1.0))?;
        Some(Hit { z: start - hit.t, normal: hit.normal, surface: hit.surface, local: hit.local })
    }

    /// Where the ray `origin + t·dir` (world, `dir` of unit length, `t > 0`
    /// only when the origin lies outside the part) first meets this part,
    /// or `None`: the perspective camera's and the shadow rays' query.
    pub fn cast(&self, origin: Vec3, dir: Vec3) -> Option<RayHit> {
        let origin = self.pose.to_local(origin);
        let dir = self.pose.unrotate(dir);
        let half = self.kind.thickness() / 2.0;
        let mut span = Interval {
            enter: f64::NEG_INFINITY,
            exit: f64::INFINITY,
            normal: Vec3::default(),
            surface: Surface::Face,
        };
        span.clip(Vec3::new(0.0, 0.0, 1.0), half, origin, dir, Surface::Face);
        span.clip(Vec3::new(0.0, 0.0, -1.0), half, origin, dir, Surface::Face);
        let hole = match self.kind {
            PartKind::HexNut { across_flats, hole, .. } => {
                for k in 0..6 {
                    let angle = f64::from(k) * std::f64::consts::FRAC_PI_3;
                    span.clip(
                        Vec3::new(angle.cos(), angle.sin(), 0.0),
                        across_flats / 2.0,
                        origin,
                        dir,
                        Surface::Side,
                    );
                }
                Some(hole / 2.0)
            }
            PartKind::Coin { diameter, .. } => {
                self.clip_disc(&mut span, origin, dir, diameter / 2.0)?;
                None
            }
            PartKind::Washer { outer, inner, .. } => {
                self.clip_disc(&mut span, origin, dir, outer / 2.0)?;
                Some(inner / 2.0)
            }
        };
        if span.enter > span.exit {
            return None;
        }
        // The solid along the ray is [enter, exit] less the hole's (c0, c1):
        // the first point of it at t >= 0 (an origin inside the metal sees
        // no hit, so a shadow ray never stops in the part it leaves).
        let bore = hole.and_then(|r| cylinder(origin, dir, r));
        let in_bore = |t: f64| bore.is_some_and(|(c0, c1)| t > c0 && t < c1);
        let (t, normal, surface) = if span.enter >= 0.0 && !in_bore(span.enter) {
            (span.enter, span.normal, span.surface)
        } else {
            let (_, c1) = bore.filter(|&(_, c1)| c1 >= span.enter.max(0.0) && c1 <= span.exit)?;
            let p = origin + dir * c1;
            (c1, Vec3::new(-p.x, -p.y, 0.0).normalized(), Surface::HoleWall)
        };
        let local = origin + dir * t;
        Some(RayHit { t, normal: self.pose.rotate(normal), surface, local })
    }

    /// Clips `span` to the inside of the cylinder of `radius`; `None` when
    /// the ray misses it.
    fn clip_disc(&self, span: &mut Interval, origin: Vec3, dir: Vec3, radius: f64) -> Option<()> {
        let (c0, c1) = cylinder(origin, dir, radius)?;
        if c0 > span.enter {
            span.enter = c0;
            let p = origin + dir * c0;
            span.normal = Vec3::new(p.x, p.y, 0.0).normalized();
            span.surface = Surface::Side;
        }
        span.exit = span.exit.min(c1);
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(kind: PartKind, z: f64) -> Part {
        Part { kind, pose: Pose::new(Vec3::new(0.0, 0.0, z), 0.0, 0.0, 0.0) }
    }

    #[test]
    fn flat_nut_has_a_top_face_a_hole_and_an_outline() {
        let nut = flat(PartKind::M8_NUT, 3.25);
        let top = nut.hit_from_above(5.0, 0.0).expect("on the metal");
        assert!((top.z - 6.5).abs() < 1e-9 && top.surface == Surface::Face);
        assert!(nut.hit_from_above(0.0, 0.0).is_none(), "the hole lets the ray through");
        assert!(nut.hit_from_above(6.4, 0.0).is_some(), "inside the flat at 6.5");
        assert!(nut.hit_from_above(6.6, 0.0).is_none(), "outside the flat");
        assert!(nut.hit_from_above(7.4 * 0.866, 7.4 * 0.5).is_some(), "near a corner (7.5 mm out, at 30°)");
        assert!(nut.hit_from_above(7.4 * 0.5, 7.4 * 0.866).is_none(), "past the flat at 60°");
    }

    #[test]
    fn coins_and_washers() {
        let coin = flat(PartKind::YEN_100, 0.85);
        assert!((coin.hit_from_above(0.0, 0.0).expect("solid").z - 1.7).abs() < 1e-9);
        assert!(coin.hit_from_above(11.4, 0.0).is_none());
        let washer = flat(PartKind::M8_WASHER, 0.8);
        assert!(washer.hit_from_above(0.0, 0.0).is_none());
        assert!(washer.hit_from_above(6.0, 0.0).is_some());
    }

    #[test]
    fn tilted_nut_shows_its_hole_wall_and_rises_on_one_side() {
        let pose = Pose::new(Vec3::new(0.0, 0.0, 5.0), 0.0, 0.5, std::f64::consts::FRAC_PI_2);
        let nut = Part { kind: PartKind::M8_NUT, pose };
        let (a, b) = (nut.hit_from_above(-5.0, 0.0), nut.hit_from_above(5.0, 0.0));
        let (a, b) = (a.expect("metal"), b.expect("metal"));
        assert!((a.z - b.z).abs() > 2.0, "tilt makes one side higher: {} vs {}", a.z, b.z);
        let wall = (-30..=30)
            .filter_map(|i| nut.hit_from_above(f64::from(i) * 0.1, 0.0))
            .any(|h| h.surface == Surface::HoleWall);
        assert!(wall, "a tilted hole shows its wall");
    }
}

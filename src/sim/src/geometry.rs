//! The little 3-D geometry the renderer needs: vectors, rigid poses, rays.

use std::ops::{Add, Mul, Neg, Sub};

/// A 3-D vector in millimetres (world: x right, y down the image, z up
/// towards the camera).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

impl Vec3 {
    /// A vector from its components.
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    /// Dot product.
    pub fn dot(self, o: Vec3) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Euclidean length.
    pub fn length(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// This vector scaled to length 1 (unchanged when it is zero).
    pub fn normalized(self) -> Vec3 {
        let l = self.length();
        if l > 0.0 {
            self * (1.0 / l)
        } else {
            self
        }
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Mul<f64> for Vec3 {
    type Output = Vec3;
    fn mul(self, s: f64) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}

impl Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        self * -1.0
    }
}

/// A rigid pose: `world = rotation · local + position`. The rotation is yaw
/// about z, then a tilt of `tilt` radians about the horizontal axis at
/// angle `tilt_axis` (the part leans that way).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Centre of the part in world millimetres.
    pub position: Vec3,
    /// In-plane rotation, radians.
    pub yaw: f64,
    /// Angle between the part's axis and the vertical, radians.
    pub tilt: f64,
    /// Direction (in the table plane) of the tilt axis, radians.
    pub tilt_axis: f64,
    rows: [Vec3; 3],
}

/// Rotation by `angle` about the unit `axis` (Rodrigues), as rows.
fn axis_angle(axis: Vec3, angle: f64) -> [Vec3; 3] {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let Vec3 { x, y, z } = axis;
    [
        Vec3::new(t * x * x + c, t * x * y - s * z, t * x * z + s * y),
        Vec3::new(t * x * y + s * z, t * y * y + c, t * y * z - s * x),
        Vec3::new(t * x * z - s * y, t * y * z + s * x, t * z * z + c),
    ]
}

fn mat_mul(a: &[Vec3; 3], b: &[Vec3; 3]) -> [Vec3; 3] {
    let col = |j: usize| match j {
        0 => Vec3::new(b[0].x, b[1].x, b[2].x),
        1 => Vec3::new(b[0].y, b[1].y, b[2].y),
        _ => Vec3::new(b[0].z, b[1].z, b[2].z),
    };
    let row = |r: Vec3| Vec3::new(r.dot(col(0)), r.dot(col(1)), r.dot(col(2)));
    [row(a[0]), row(a[1]), row(a[2])]
}

impl Pose {
    /// A pose from its parameters.
    pub fn new(position: Vec3, yaw: f64, tilt: f64, tilt_axis: f64) -> Self {
        let yaw_m = axis_angle(Vec3::new(0.0, 0.0, 1.0), yaw);
        let tilt_m = axis_angle(Vec3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0), tilt);
        Self { position, yaw, tilt, tilt_axis, rows: mat_mul(&tilt_m, &yaw_m) }
    }

    /// A local direction in world coordinates.
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        Vec3::new(self.rows[0].dot(v), self.rows[1].dot(v), self.rows[2].dot(v))
    }

    /// A world direction in local coordinates (the transpose).
    pub fn unrotate(&self, v: Vec3) -> Vec3 {
        let [a, b, c] = self.rows;
        Vec3::new(
            a.x * v.x + b.x * v.y + c.x * v.z,
            a.y * v.x + b.y * v.y + c.y * v.z,
            a.z * v.x + b.z * v.y + c.z * v.z,
        )
    }

    /// A world point in local coordinates.
    pub fn to_local(&self, p: Vec3) -> Vec3 {
        self.unrotate(p - self.position)
    }

    /// The part's axis (local +z) in world coordinates.
    pub fn axis(&self) -> Vec3 {
        self.rotate(Vec3::new(0.0, 0.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn rotation_round_trips_and_tilts_the_axis() {
        let pose = Pose::new(Vec3::new(1.0, 2.0, 3.0), 0.7, 0.4, 1.1);
        let v = Vec3::new(0.3, -1.2, 2.0);
        assert!(close(pose.unrotate(pose.rotate(v)), v));
        assert!((pose.axis().z - 0.4f64.cos()).abs() < 1e-12);
        let flat = Pose::new(Vec3::default(), 0.5, 0.0, 0.0);
        assert!(close(flat.rotate(Vec3::new(1.0, 0.0, 0.0)), Vec3::new(0.5f64.cos(), 0.5f64.sin(), 0.0)));
    }
}

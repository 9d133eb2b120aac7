//! Obstacle solids (spheres, vertical cylinders, axis-aligned boxes), their motion and clearance.
//!
//! Clearance is the distance from a point to the obstacle's solid, negative inside: the same
//! quantity docs/contracts.md defines for `min_obstacle_clearance_m` and `min_building_clearance_m`.

use crate::geom::Vec3;

/// The solid's shape, in its own frame around `center`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A ball of `radius_m` around the centre.
    Sphere { radius_m: f64 },
    /// A vertical cylinder: axis through the centre, spanning `center.z +- height_m / 2`.
    Cylinder { radius_m: f64, height_m: f64 },
    /// An axis-aligned box with these half extents around the centre (buildings).
    Box { half_extents_m: Vec3 },
}

/// One obstacle: a solid that is static or moves at a constant velocity from `start_s` on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Stable id (1-based, in scenario order; buildings and obstacles are numbered apart).
    pub id: u32,
    pub shape: Shape,
    /// Centre at t = 0, fleet ENU metres.
    pub center0_enu_m: Vec3,
    /// Velocity once moving, fleet ENU m/s.
    pub vel_enu_mps: Vec3,
    /// Time at which the motion starts, seconds.
    pub start_s: f64,
}

/// The point of an obstacle's surface nearest to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Nearest surface point, fleet ENU metres.
    pub point_enu_m: Vec3,
    /// Signed distance from the query point to the solid: positive outside, negative inside.
    pub clearance_m: f64,
    /// Unit vector from the obstacle towards the query point (outward normal at `point_enu_m`).
    pub outward: Vec3,
}

impl Obstacle {
    /// A static axis-aligned box from its min and max corners (a building).
    pub fn building(id: u32, min_enu_m: Vec3, max_enu_m: Vec3) -> Self {
        Obstacle {
            id,
            shape: Shape::Box {
                half_extents_m: (max_enu_m - min_enu_m) / 2.0,
            },
            center0_enu_m: (min_enu_m + max_enu_m) / 2.0,
            vel_enu_mps: Vec3::zeros(),
            start_s: 0.0,
        }
    }

    /// Centre at time `t_s`: `center0 + velocity * max(0, t - start_s)`.
    pub fn center_at(&self, t_s: f64) -> Vec3 {
        self.center0_enu_m + self.vel_enu_mps * (t_s - self.start_s).max(0.0)
    }

    /// Velocity at time `t_s` (zero before `start_s`).
    pub fn velocity_at(&self, t_s: f64) -> Vec3 {
        if t_s >= self.start_s {
            self.vel_enu_mps
        } else {
            Vec3::zeros()
        }
    }

    /// The obstacle's "radius" `r_ok` in the pigeon law (Eq. 9, 11): the radial size for spheres
    /// and cylinders. Boxes enter with 0 because their distance is already taken to the surface.
    pub fn pigeon_radius_m(&self) -> f64 {
        match self.shape {
            Shape::Sphere { radius_m } | Shape::Cylinder { radius_m, .. } => radius_m,
            Shape::Box { .. } => 0.0,
        }
    }

    /// True for boxes (buildings).
    pub fn is_box(&self) -> bool {
        matches!(self.shape, Shape::Box { .. })
    }

    /// Axis-aligned bounding box at time `t_s` as (min, max).
    pub fn aabb_at(&self, t_s: f64) -> (Vec3, Vec3) {
        let c = self.center_at(t_s);
        let h = match self.shape {
            Shape::Sphere { radius_m } => Vec3::repeat(radius_m),
            Shape::Cylinder { radius_m, height_m } => Vec3::new(radius_m, radius_m, height_m / 2.0),
            Shape::Box { half_extents_m } => half_extents_m,
        };
        (c - h, c + h)
    }

    /// Nearest surface point to `p_enu_m` at time `t_s`, with the signed clearance.
    pub fn nearest(&self, p_enu_m: &Vec3, t_s: f64) -> SurfacePoint {
        let c = self.center_at(t_s);
        let d = p_enu_m - c;
        match self.shape {
            Shape::Sphere { radius_m } => {
                let n = d.norm();
                let outward = if n > 1e-12 { d / n } else { Vec3::z() };
                SurfacePoint {
                    point_enu_m: c + outward * radius_m,
                    clearance_m: n - radius_m,
                    outward,
                }
            }
            Shape::Cylinder { radius_m, height_m } => {
                nearest_cylinder(&c, &d, radius_m, height_m / 2.0)
            }
            Shape::Box { half_extents_m } => nearest_box(&c, &d, &half_extents_m),
        }
    }

    /// Signed clearance from `p_enu_m` to the solid at `t_s`.
    pub fn clearance(&self, p_enu_m: &Vec3, t_s: f64) -> f64 {
        self.nearest(p_enu_m, t_s).clearance_m
    }
}

fn nearest_cylinder(c: &Vec3, d: &Vec3, r: f64, hz: f64) -> SurfacePoint {
    let radial = Vec3::new(d.x, d.y, 0.0);
    let rho = radial.norm();
    let radial_dir = if rho > 1e-12 { radial / rho } else { Vec3::x() };
    let dz = d.z;
    if rho <= r && dz.abs() <= hz {
        // Inside: leave through the nearer of the side and the cap.
        let to_side = r - rho;
        let to_cap = hz - dz.abs();
        if to_side <= to_cap {
            let point = c + radial_dir * r + Vec3::z() * dz;
            SurfacePoint {
                point_enu_m: point,
                clearance_m: -to_side,
                outward: radial_dir,
            }
        } else {
            let sz = dz.signum_or_one();
            let point = c + radial + Vec3::z() * (sz * hz);
            SurfacePoint {
                point_enu_m: point,
                clearance_m: -to_cap,
                outward: Vec3::z() * sz,
            }
        }
    } else {
        let q_radial = if rho > r { radial_dir * r } else { radial };
        let q_z = dz.clamp(-hz, hz);
        let point = c + q_radial + Vec3::z() * q_z;
        let off = (c + d) - point;
        let n = off.norm();
        SurfacePoint {
            point_enu_m: point,
            clearance_m: n,
            outward: off / n.max(1e-12),
        }
    }
}

fn nearest_box(c: &Vec3, d: &Vec3, h: &Vec3) -> SurfacePoint {
    let inside = (0..3).all(|k| d[k].abs() <= h[k]);
    if inside {
        // Leave through the nearest face.
        let (k, depth) = (0..3)
            .map(|k| (k, h[k] - d[k].abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("three axes");
        let mut point = c + d;
        let s = d[k].signum_or_one();
        point[k] = c[k] + s * h[k];
        let mut outward = Vec3::zeros();
        outward[k] = s;
        SurfacePoint {
            point_enu_m: point,
            clearance_m: -depth,
            outward,
        }
    } else {
        let q = Vec3::new(
            d.x.clamp(-h.x, h.x),
            d.y.clamp(-h.y, h.y),
            d.z.clamp(-h.z, h.z),
        );
        let off = d - q;
        let n = off.norm();
        SurfacePoint {
            point_enu_m: c + q,
            clearance_m: n,
            outward: off / n.max(1e-12),
        }
    }
}

trait SignumOrOne {
    fn signum_or_one(self) -> f64;
}

impl SignumOrOne for f64 {
    /// Like `signum`, but 0 maps to +1 so that ties resolve deterministically.
    fn signum_or_one(self) -> f64 {
        if self < 0.0 {
            -1.0
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(r: f64) -> Obstacle {
        Obstacle {
            id: 1,
            shape: Shape::Sphere { radius_m: r },
            center0_enu_m: Vec3::new(10.0, 0.0, 5.0),
            vel_enu_mps: Vec3::new(0.1, 0.025, 0.0),
            start_s: 42.0,
        }
    }

    #[test]
    fn moving_centre_starts_at_start_s() {
        let o = sphere(1.0);
        assert_eq!(o.center_at(0.0), o.center0_enu_m);
        assert_eq!(o.center_at(42.0), o.center0_enu_m);
        let c = o.center_at(52.0);
        assert!((c - Vec3::new(11.0, 0.25, 5.0)).norm() < 1e-12);
        assert_eq!(o.velocity_at(10.0), Vec3::zeros());
    }

    #[test]
    fn sphere_clearance_outside_and_inside() {
        let o = sphere(1.0);
        let p = Vec3::new(13.0, 0.0, 5.0);
        let s = o.nearest(&p, 0.0);
        assert!((s.clearance_m - 2.0).abs() < 1e-12);
        assert!((s.outward - Vec3::x()).norm() < 1e-12);
        assert!((o.clearance(&Vec3::new(10.5, 0.0, 5.0), 0.0) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn cylinder_side_cap_and_rim() {
        let o = Obstacle {
            id: 1,
            shape: Shape::Cylinder {
                radius_m: 1.0,
                height_m: 10.0,
            },
            center0_enu_m: Vec3::new(0.0, 0.0, 5.0),
            vel_enu_mps: Vec3::zeros(),
            start_s: 0.0,
        };
        // Beside the side.
        assert!((o.clearance(&Vec3::new(3.0, 0.0, 5.0), 0.0) - 2.0).abs() < 1e-12);
        // Above the top cap (top at z = 10).
        assert!((o.clearance(&Vec3::new(0.5, 0.0, 12.0), 0.0) - 2.0).abs() < 1e-12);
        // Diagonal from the rim (1, 0, 10).
        let c = o.clearance(&Vec3::new(4.0, 0.0, 14.0), 0.0);
        assert!((c - 5.0).abs() < 1e-12);
        // Inside, nearer the side than the cap.
        assert!((o.clearance(&Vec3::new(0.8, 0.0, 5.0), 0.0) + 0.2).abs() < 1e-12);
        // Inside, nearer the bottom cap (z = 0).
        let s = o.nearest(&Vec3::new(0.0, 0.0, 0.1), 0.0);
        assert!((s.clearance_m + 0.1).abs() < 1e-12);
        assert_eq!(s.outward, -Vec3::z());
    }

    #[test]
    fn box_faces_edges_and_inside() {
        let b = Obstacle::building(1, Vec3::new(30.0, 3.0, 0.0), Vec3::new(45.0, 20.0, 20.0));
        // In the gap, 2 m south of the south face.
        assert!((b.clearance(&Vec3::new(35.0, 1.0, 5.0), 0.0) - 2.0).abs() < 1e-12);
        // Off the corner edge (30, 3): 3-4-5.
        assert!((b.clearance(&Vec3::new(27.0, -1.0, 5.0), 0.0) - 5.0).abs() < 1e-12);
        // Inside, 1 m from the west face.
        let s = b.nearest(&Vec3::new(31.0, 10.0, 5.0), 0.0);
        assert!((s.clearance_m + 1.0).abs() < 1e-12);
        assert_eq!(s.outward, -Vec3::x());
        assert_eq!(b.pigeon_radius_m(), 0.0);
    }
}

//! Obstacle map in the companion's local frame (any right-handed metric frame;
//! the project uses NED metres). Shapes are axis-aligned boxes and cylinders
//! whose axis is the frame's z axis.
//!
//! Exact distance queries go through parry3d-f64; the grid builder uses the
//! analytic [`Shape::signed_distance`] instead because it is much cheaper per
//! cell and gives the same value (tests cross-check the two).

use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{Cuboid, Cylinder};

/// One obstacle primitive.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box: `center` ± `half` (metres).
    Box { center: Vector3<f64>, half: Vector3<f64> },
    /// Cylinder with its axis along z, spanning `z_min..=z_max`.
    Cylinder {
        center_xy: [f64; 2],
        radius: f64,
        z_min: f64,
        z_max: f64,
    },
}

impl Shape {
    /// Signed distance from `p` to the surface: positive outside, negative
    /// inside (minus the depth to the nearest face), 0 on the surface.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Box { center, half } => {
                let q = (p - center).abs() - half;
                let outside = q.map(|c| c.max(0.0)).norm();
                let inside = q.x.max(q.y).max(q.z).min(0.0);
                outside + inside
            }
            Shape::Cylinder {
                center_xy,
                radius,
                z_min,
                z_max,
            } => {
                let dr = (p.x - center_xy[0]).hypot(p.y - center_xy[1]) - radius;
                let dz = (z_min - p.z).max(p.z - z_max);
                let outside = dr.max(0.0).hypot(dz.max(0.0));
                outside + dr.max(dz).min(0.0)
            }
        }
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn aabb(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Shape::Box { center, half } => (center - half, center + half),
            Shape::Cylinder {
                center_xy: [x, y],
                radius: r,
                z_min,
                z_max,
            } => (Vector3::new(x - r, y - r, *z_min), Vector3::new(x + r, y + r, *z_max)),
        }
    }

    fn validate(&self, i: usize) -> Result<(), String> {
        let ok = match self {
            Shape::Box { center, half } => {
                center.iter().all(|c| c.is_finite()) && half.iter().all(|h| h.is_finite() && *h >= 0.0)
            }
            Shape::Cylinder {
                center_xy,
                radius,
                z_min,
                z_max,
            } => {
                center_xy.iter().all(|c| c.is_finite())
                    && radius.is_finite()
                    && *radius >= 0.0
                    && z_min.is_finite()
                    && z_max.is_finite()
                    && z_min <= z_max
            }
        };
        if ok {
            Ok(())
        } else {
            Err(format!("obstacle #{i} has non-finite or negative dimensions: {self:?}"))
        }
    }
}

/// Parry's view of one shape: its local frame is centred on the shape.
#[derive(Clone, Debug)]
enum ParryShape {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

/// Static obstacle set plus the planning bounds.
#[derive(Clone, Debug)]
pub struct ObstacleMap {
    shapes: Vec<Shape>,
    parry: Vec<(ParryShape, Pose)>,
    bounds_min: Vector3<f64>,
    bounds_max: Vector3<f64>,
}

impl ObstacleMap {
    /// Builds the map. Without explicit `bounds` the world is the union of the
    /// obstacles' boxes grown by `margin_m` on every side; with them, `margin_m`
    /// is ignored and the bounds are taken as given.
    pub fn new(
        shapes: Vec<Shape>,
        bounds: Option<(Vector3<f64>, Vector3<f64>)>,
        margin_m: f64,
    ) -> Result<Self, String> {
        for (i, s) in shapes.iter().enumerate() {
            s.validate(i)?;
        }
        let (bounds_min, bounds_max) = match bounds {
            Some((lo, hi)) => (lo, hi),
            None => {
                if !(margin_m.is_finite() && margin_m >= 0.0) {
                    return Err(format!("margin {margin_m} m must be finite and >= 0"));
                }
                let mut it = shapes.iter().map(Shape::aabb);
                let Some(first) = it.next() else {
                    return Err("the world has no obstacles and no bounds".into());
                };
                let (lo, hi) = it.fold(first, |(lo, hi), (a, b)| (lo.inf(&a), hi.sup(&b)));
                let m = Vector3::repeat(margin_m);
                (lo - m, hi + m)
            }
        };
        let finite = bounds_min.iter().chain(bounds_max.iter()).all(|v| v.is_finite());
        if !finite || (0..3).any(|a| bounds_min[a] >= bounds_max[a]) {
            return Err(format!(
                "bounds {} .. {} m are empty or not finite",
                fmt_p(&bounds_min),
                fmt_p(&bounds_max)
            ));
        }
        let parry = shapes.iter().map(to_parry).collect();
        Ok(Self {
            shapes,
            parry,
            bounds_min,
            bounds_max,
        })
    }

    /// Exact signed distance to the nearest obstacle surface: positive outside
    /// every obstacle, negative inside one (see [`Self::nearest`]), and
    /// `f64::INFINITY` when the map has no obstacles.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.surface_point(p).map_or(f64::INFINITY, |(_, d)| d)
    }

    /// Nearest surface point and its signed distance (parry point projection).
    /// Inside overlapping shapes the depth is that of the deepest single shape,
    /// which is a lower bound on the depth in their union. `None` without
    /// obstacles or for a non-finite `p`.
    pub fn surface_point(&self, p: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
        if !p.iter().all(|c| c.is_finite()) {
            return None;
        }
        let q: Vector = (*p).into();
        let mut best: Option<(Vector3<f64>, f64)> = None;
        for (shape, pose) in &self.parry {
            // solid = false: we want the boundary point even from inside.
            let proj = match shape {
                ParryShape::Cuboid(c) => c.project_point(pose, q, false),
                ParryShape::Cylinder(c) => c.project_point(pose, q, false),
            };
            let d = (proj.point - q).length();
            let d = if proj.is_inside { -d } else { d };
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((proj.point.into(), d));
            }
        }
        best
    }

    /// True if `p` lies within the closed planning bounds.
    pub fn inside_bounds(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|a| p[a] >= self.bounds_min[a] && p[a] <= self.bounds_max[a])
    }

    /// Planning bounds `(min, max)`.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.bounds_min, self.bounds_max)
    }

    /// The obstacles, in insertion order.
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }
}

fn to_parry(s: &Shape) -> (ParryShape, Pose) {
    match s {
        Shape::Box { center, half } => (
            ParryShape::Cuboid(Cuboid::new((*half).into())),
            Pose::from_translation((*center).into()),
        ),
        Shape::Cylinder {
            center_xy,
            radius,
            z_min,
            z_max,
        } => {
            let c = Vector::new(center_xy[0], center_xy[1], 0.5 * (z_min + z_max));
            // Parry's cylinder axis is its local y; +90° about x maps y onto z.
            let rot = Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2);
            let cyl = Cylinder::new(0.5 * (z_max - z_min), *radius);
            (ParryShape::Cylinder(cyl), Pose::from_parts(c, rot))
        }
    }
}

/// Formats a point as `(x, y, z)` with centimetre precision for messages.
pub fn fmt_p(p: &Vector3<f64>) -> String {
    format!("({:.2}, {:.2}, {:.2})", p.x, p.y, p.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::cmd::planner_scenarios::unit;
    use rand::SeedableRng;
    use rand_xoshiro::SplitMix64;

    fn sample_map() -> ObstacleMap {
        let shapes = vec![
            Shape::Box {
                center: Vector3::new(5.0, 5.0, -1.0),
                half: Vector3::new(1.0, 1.5, 2.0),
            },
            Shape::Cylinder {
                center_xy: [2.0, 8.0],
                radius: 0.5,
                z_min: -4.0,
                z_max: 0.0,
            },
        ];
        ObstacleMap::new(shapes, None, 1.0).unwrap()
    }

    #[test]
    fn bounds_from_obstacles_plus_margin() {
        let m = sample_map();
        let (lo, hi) = m.bounds();
        assert!((lo - Vector3::new(0.5, 2.5, -5.0)).norm() < 1e-12);
        assert!((hi - Vector3::new(7.0, 9.5, 2.0)).norm() < 1e-12);
        assert!(m.inside_bounds(&Vector3::new(1.0, 3.0, 0.0)));
        assert!(!m.inside_bounds(&Vector3::new(0.0, 3.0, 0.0)));
        assert_eq!(m.len(), 2);
    }

    #[test]
    fn empty_world_is_an_error() {
        let e = ObstacleMap::new(vec![], None, 1.0).unwrap_err();
        assert_eq!(e, "the world has no obstacles and no bounds");
        let m = ObstacleMap::new(vec![], Some((Vector3::zeros(), Vector3::repeat(1.0))), 0.0).unwrap();
        assert_eq!(m.distance(&Vector3::repeat(0.5)), f64::INFINITY);
        assert!(m.surface_point(&Vector3::repeat(0.5)).is_none());
    }

    #[test]
    fn bad_input_is_an_error() {
        let bad = Shape::Box {
            center: Vector3::zeros(),
            half: Vector3::new(1.0, -1.0, 1.0),
        };
        assert!(
            ObstacleMap::new(vec![bad], None, 0.0)
                .unwrap_err()
                .contains("obstacle #0")
        );
        let nan = Shape::Cylinder {
            center_xy: [f64::NAN, 0.0],
            radius: 1.0,
            z_min: 0.0,
            z_max: 1.0,
        };
        assert!(ObstacleMap::new(vec![nan], None, 0.0).is_err());
        let b = Some((Vector3::zeros(), Vector3::new(1.0, 0.0, 1.0)));
        assert!(ObstacleMap::new(vec![], b, 0.0).unwrap_err().contains("empty"));
        let m = sample_map();
        assert!(m.surface_point(&Vector3::new(f64::NAN, 0.0, 0.0)).is_none());
    }

    #[test]
    fn known_distances() {
        let m = sample_map();
        // 1 m north of the box's +x face.
        let (pt, d) = m.surface_point(&Vector3::new(7.0, 5.0, -1.0)).unwrap();
        assert!((d - 1.0).abs() < 1e-12 && (pt - Vector3::new(6.0, 5.0, -1.0)).norm() < 1e-12);
        // Inside the box, 0.25 m from the -y face.
        assert!((m.distance(&Vector3::new(5.0, 3.75, -1.0)) + 0.25).abs() < 1e-12);
        // Beside the cylinder, and above its top cap (z_min = -4 is the top in NED).
        assert!((m.distance(&Vector3::new(2.0, 9.0, -2.0)) - 0.5).abs() < 1e-12);
        let (pt, d) = m.surface_point(&Vector3::new(2.1, 8.0, -4.3)).unwrap();
        assert!((d - 0.3).abs() < 1e-12 && (pt.z + 4.0).abs() < 1e-12);
    }

    #[test]
    fn analytic_matches_parry() {
        let m = sample_map();
        let mut s = SplitMix64::seed_from_u64(7);
        for _ in 0..5000 {
            let p = Vector3::new(unit(&mut s) * 9.0, unit(&mut s) * 11.0 + 1.0, unit(&mut s) * 8.0 - 6.0);
            let analytic = m
                .shapes()
                .iter()
                .map(|sh| sh.signed_distance(&p))
                .fold(f64::INFINITY, f64::min);
            let (pt, d) = m.surface_point(&p).unwrap();
            assert!((analytic - d).abs() < 1e-9, "p={p:?}: analytic {analytic} vs parry {d}");
            assert!(((pt - p).norm() - d.abs()).abs() < 1e-9);
        }
    }
}

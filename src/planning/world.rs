//! The companion's map from a world file. World files are the simulator's own format (ENU, z up,
//! origin at the takeoff point, `config/worlds/*.toml`); the planner works in the companion's local
//! NED frame, whose origin the autopilot puts at the takeoff point too. This is the one place the
//! companion converts a world: boxes keep their edges (x and y swap), cylinders stand from the
//! ground (z = 0) up to z = -height.

use super::obstacles::{ObstacleMap, Shape};
use crate::frames::enu_to_ned;
use nalgebra::Vector3;
use wind_common::world::WorldFile;

/// The map of a world file in local NED. A world without `bounds` gets the obstacles' extent
/// grown by `margin_m`, and always the ground (z = 0) and `ceiling_m` of height in its box.
pub fn obstacle_map(world: &WorldFile, margin_m: f64, ceiling_m: f64) -> Result<ObstacleMap, String> {
    let mut shapes = Vec::new();
    for b in &world.boxes {
        let [sx, sy, sz] = b.size_m;
        shapes.push(Shape::Box {
            center: enu_to_ned(&Vector3::from(b.center_m)),
            half: Vector3::new(sy, sx, sz) / 2.0,
        });
    }
    for c in &world.cylinders {
        let [east, north] = c.center_xy_m;
        shapes.push(Shape::Cylinder {
            center_xy: [north, east],
            radius: c.radius_m,
            z_min: -c.height_m,
            z_max: 0.0,
        });
    }
    let bounds = match &world.bounds {
        Some(b) => {
            let (lo, hi) = (enu_to_ned(&Vector3::from(b.min_m)), enu_to_ned(&Vector3::from(b.max_m)));
            Some((lo.inf(&hi), lo.sup(&hi)))
        }
        None if shapes.is_empty() => None,
        None => {
            let m = Vector3::repeat(margin_m);
            let (mut lo, mut hi) = shapes.iter().map(Shape::aabb).fold(
                (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)),
                |(lo, hi), (a, b)| (lo.inf(&a), hi.sup(&b)),
            );
            lo -= m;
            hi += m;
            lo.z = lo.z.min(-ceiling_m);
            hi.z = hi.z.max(0.0);
            Some((lo, hi))
        }
    };
    ObstacleMap::new(shapes, bounds, margin_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wind_common::config_file::parse_toml;

    #[test]
    fn a_box_east_of_home_lies_on_the_ned_y_axis_and_a_cylinder_stands_up_to_minus_height() {
        let w: WorldFile = parse_toml(
            "w.toml",
            "[[box]]\ncenter_m = [5, 0, 1]\nsize_m = [2, 4, 2]\n[[cylinder]]\ncenter_xy_m = [0, 3]\nradius_m = 0.5\nheight_m = 6\n",
        )
        .unwrap();
        let map = obstacle_map(&w, 1.0, 5.0).unwrap();
        // The box: east 5 m -> NED y 5, its 2 m east-west size is along NED y.
        assert!(map.distance(&Vector3::new(0.0, 5.0, -1.0)) < 0.0);
        assert!((map.distance(&Vector3::new(0.0, 6.5, -1.0)) - 0.5).abs() < 1e-9);
        assert!((map.distance(&Vector3::new(2.5, 5.0, -1.0)) - 0.5).abs() < 1e-9);
        // The cylinder: north 3 m, from the ground to 6 m up.
        assert!(map.distance(&Vector3::new(3.0, 0.0, -5.9)) < 0.0);
        assert!(map.distance(&Vector3::new(3.0, 0.0, -6.5)) > 0.4);
        let (lo, hi) = map.bounds();
        assert!(lo.z <= -6.0 && hi.z >= 0.0 && lo.y <= 3.0 && hi.y >= 7.0, "{lo} {hi}");
    }

    #[test]
    fn explicit_bounds_convert_and_an_empty_world_needs_them() {
        let w: WorldFile = parse_toml("w.toml", "[bounds]\nmin_m = [-1, -2, 0]\nmax_m = [10, 20, 5]\n").unwrap();
        let map = obstacle_map(&w, 1.0, 5.0).unwrap();
        assert_eq!(
            map.bounds(),
            (Vector3::new(-2.0, -1.0, -5.0), Vector3::new(20.0, 10.0, 0.0))
        );
        let empty = WorldFile::default();
        let e = obstacle_map(&empty, 1.0, 5.0).err().unwrap();
        assert!(e.contains("no obstacles and no bounds"), "{e}");
    }
}

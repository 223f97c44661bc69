//! Foxglove's 3D view of a cycle: the transform tree base → flange → sensor → peg tip (plus
//! base → hole) on `/tf`, and the peg, hole and force arrow on `/scene`.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform, Log, Pose, Quaternion,
    SceneEntity, SceneUpdate, Timestamp, Vector3, log::Level as FoxLevel,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3 as V3};

use crate::record::{CycleRecord, Level, SceneGeometry};

/// Frame ids of the transform tree; `FRAME_SENSOR` is also the `WrenchStamped` frame id.
pub const FRAME_BASE: &str = "base";
/// The flange frame {W}.
pub const FRAME_FLANGE: &str = "flange";
/// The sensor frame {S}.
pub const FRAME_SENSOR: &str = "ft_sensor";
/// The peg-tip frame {T}.
pub const FRAME_TIP: &str = "peg_tip";
/// The hole frame {H}.
pub const FRAME_HOLE: &str = "hole";

/// Arrow length per newton of force, m/N: the paper's 76 N insertion force draws 76 mm long,
/// the scale of the peg.
const ARROW_M_PER_N: f64 = 0.001;

pub(crate) fn isometry(pose: &[f64; 7]) -> Isometry3<f64> {
    let [x, y, z, qx, qy, qz, qw] = *pose;
    let q = nalgebra::Quaternion::new(qw, qx, qy, qz);
    // A zero quaternion (unset pose) normalises to NaN; treat it as the identity.
    let rotation = if q.norm() > 0.0 {
        UnitQuaternion::from_quaternion(q)
    } else {
        UnitQuaternion::identity()
    };
    Isometry3::from_parts(Translation3::new(x, y, z), rotation)
}

pub(crate) fn timestamp(t_ns: u64) -> Timestamp {
    let sec = u32::try_from(t_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (t_ns % 1_000_000_000) as u32)
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose {
        position: Some(Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

fn transform(t_ns: u64, parent: &str, child: &str, iso: &Isometry3<f64>) -> FrameTransform {
    let p = pose(iso);
    FrameTransform {
        timestamp: Some(timestamp(t_ns)),
        parent_frame_id: parent.to_owned(),
        child_frame_id: child.to_owned(),
        translation: p.position,
        rotation: p.orientation,
    }
}

/// The transforms of one cycle, parent before child: base → flange (measured), flange →
/// sensor, sensor → tip (static), base → hole (static). All are re-sent every viewing tick so
/// Foxglove has the whole tree wherever the user seeks.
pub(crate) fn transforms(
    t_ns: u64,
    rec: &CycleRecord,
    scene: &SceneGeometry,
) -> [FrameTransform; 4] {
    let flange_from_sensor = isometry(&scene.flange_from_sensor);
    let sensor_from_tip = flange_from_sensor.inverse() * isometry(&scene.flange_from_tip);
    [
        transform(
            t_ns,
            FRAME_BASE,
            FRAME_FLANGE,
            &isometry(&rec.base_from_flange),
        ),
        transform(t_ns, FRAME_FLANGE, FRAME_SENSOR, &flange_from_sensor),
        transform(t_ns, FRAME_SENSOR, FRAME_TIP, &sensor_from_tip),
        transform(
            t_ns,
            FRAME_BASE,
            FRAME_HOLE,
            &isometry(&scene.base_from_hole),
        ),
    ]
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn entity(t_ns: u64, frame_id: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(t_ns)),
        frame_id: frame_id.to_owned(),
        id: id.to_owned(),
        // Follow `/tf` as the frames move, instead of staying where they were at `timestamp`.
        frame_locked: true,
        ..Default::default()
    }
}

/// The scene of one cycle: the peg (a cylinder behind the tip), the hole (a block of four
/// walls around a square bore of the hole's diameter), and the external force on the peg as
/// an arrow at the tip, `ARROW_M_PER_N` long per newton.
pub(crate) fn scene_update(t_ns: u64, rec: &CycleRecord, scene: &SceneGeometry) -> SceneUpdate {
    let mut peg = entity(t_ns, FRAME_TIP, "peg");
    let d = 2.0 * scene.peg_radius_m;
    peg.cylinders.push(CylinderPrimitive {
        // The peg extends from the tip back towards the flange, along −z_T.
        pose: Some(pose(&Isometry3::translation(
            0.0,
            0.0,
            -scene.peg_length_m / 2.0,
        ))),
        size: Some(Vector3 {
            x: d,
            y: d,
            z: scene.peg_length_m,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: color(0.2, 0.5, 0.9, 1.0),
    });

    let mut hole = entity(t_ns, FRAME_HOLE, "hole");
    let (r, depth) = (scene.hole_radius_m, scene.hole_depth_m);
    let wall = r.max(0.005); // wall thickness, m: as wide as the bore's radius, at least 5 mm
    let outer = 2.0 * (r + wall);
    for (cx, cy, sx, sy) in [
        (r + wall / 2.0, 0.0, wall, outer),
        (-(r + wall / 2.0), 0.0, wall, outer),
        (0.0, r + wall / 2.0, 2.0 * r, wall),
        (0.0, -(r + wall / 2.0), 2.0 * r, wall),
    ] {
        hole.cubes.push(CubePrimitive {
            // {H} z points into the hole: the block spans z ∈ [0, depth].
            pose: Some(pose(&Isometry3::translation(cx, cy, depth / 2.0))),
            size: Some(Vector3 {
                x: sx,
                y: sy,
                z: depth,
            }),
            color: color(0.6, 0.6, 0.6, 0.6),
        });
    }

    let mut force = entity(t_ns, FRAME_TIP, "force");
    let tip_from_sensor = (isometry(&scene.flange_from_sensor).inverse()
        * isometry(&scene.flange_from_tip))
    .inverse();
    let [fx, fy, fz, ..] = rec.wrench_ext_in_sensor;
    let f_in_tip = tip_from_sensor.rotation * V3::new(fx, fy, fz);
    let magnitude = f_in_tip.norm();
    if magnitude.is_finite() && magnitude > 0.0 {
        // An arrow points along +x of its pose.
        let rotation = UnitQuaternion::rotation_between(&V3::x(), &f_in_tip).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&V3::z_axis(), std::f64::consts::PI)
        });
        let length = magnitude * ARROW_M_PER_N;
        force.arrows.push(ArrowPrimitive {
            pose: Some(pose(&Isometry3::from_parts(
                Translation3::identity(),
                rotation,
            ))),
            shaft_length: 0.8 * length,
            shaft_diameter: 0.002,
            head_length: 0.2 * length,
            head_diameter: 0.005,
            color: color(0.9, 0.2, 0.1, 1.0),
        });
    }

    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![peg, hole, force],
    }
}

/// A program log line.
pub(crate) fn log_line(t_ns: u64, level: Level, message: String) -> Log {
    let level = match level {
        Level::Debug => FoxLevel::Debug,
        Level::Info => FoxLevel::Info,
        Level::Warning => FoxLevel::Warning,
        Level::Error => FoxLevel::Error,
    };
    Log {
        timestamp: Some(timestamp(t_ns)),
        level: level as i32,
        message,
        name: "peghole".to_owned(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_composes_to_the_tip_pose() {
        let scene = SceneGeometry {
            flange_from_sensor: [
                0.0,
                0.0,
                0.01,
                0.0,
                0.0,
                0.38268343236508984,
                0.9238795325112867,
            ],
            flange_from_tip: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        let rec = CycleRecord {
            base_from_flange: [0.4, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let tfs = transforms(0, &rec, &scene);
        let iso = |t: &FrameTransform| {
            let (p, q) = (
                t.translation.as_ref().unwrap(),
                t.rotation.as_ref().unwrap(),
            );
            isometry(&[p.x, p.y, p.z, q.x, q.y, q.z, q.w])
        };
        let base_from_tip = iso(&tfs[0]) * iso(&tfs[1]) * iso(&tfs[2]);
        let expected = isometry(&rec.base_from_flange) * isometry(&scene.flange_from_tip);
        // Composition of three unit quaternions: rounding of order 1e-16 per product.
        assert!((base_from_tip.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(base_from_tip.rotation.angle_to(&expected.rotation) < 1e-12);
        assert_eq!(
            tfs.map(|t| (t.parent_frame_id, t.child_frame_id)),
            [
                ("base", "flange"),
                ("flange", "ft_sensor"),
                ("ft_sensor", "peg_tip"),
                ("base", "hole")
            ]
            .map(|(a, b)| (a.to_owned(), b.to_owned()))
        );
    }

    #[test]
    fn force_arrow_points_along_the_force_in_the_tip_frame() {
        // {S} rotated +90° about z from {T} (tip_from_sensor = Rz(90°)): f_S = +x  ⇒  f_T = +y.
        let scene = SceneGeometry {
            flange_from_sensor: [0.0, 0.0, 0.0, 0.0, 0.0, (0.5f64).sqrt(), (0.5f64).sqrt()],
            ..Default::default()
        };
        let rec = CycleRecord {
            wrench_ext_in_sensor: [20.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let update = scene_update(0, &rec, &scene);
        let arrow = &update.entities[2].arrows[0];
        let o = arrow.pose.as_ref().unwrap().orientation.as_ref().unwrap();
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
        let dir = q * V3::x();
        assert!((dir - V3::y()).norm() < 1e-12, "arrow direction {dir}");
        assert!((arrow.shaft_length + arrow.head_length - 0.020).abs() < 1e-15);
    }
}

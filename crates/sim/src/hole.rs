//! The hole block as a compound of flat staves (sim-rapier.md §4.3): N bore staves, N chamfer
//! staves, N top-surface staves and a bottom plate, all in the hole frame {H} (origin at the
//! entry centre, z down the bore axis, material at z > 0).

use rapier3d_f64::math::{Pose, Rotation, Vector};
use rapier3d_f64::prelude::SharedShape;

use crate::config::GeometryConfig;

/// Width of the flat top surface around the chamfer, m: wide enough to catch a peg that
/// misses the hole by several millimetres.
const TOP_RING_WIDTH_M: f64 = 0.015;

/// Each stave is this much wider than the facet it carries, so neighbours overlap behind the
/// facet corner (the overlap stays inside the material, see `bore_staves`) and no crack opens.
const STAVE_OVERLAP: f64 = 1.05;

/// The compound's children, poses in {H}.
pub(crate) fn hole_shapes(g: &GeometryConfig) -> Vec<(Pose, SharedShape)> {
    let radius = 0.5 * g.hole_diameter_m;
    let n = g.bore_staves as usize;
    let t = g.wall_thickness_m;
    let c = g.chamfer_m;
    let half_angle = std::f64::consts::PI / n as f64;
    let mut shapes = Vec::with_capacity(3 * n + 1);

    // Without a chamfer the top ring's inner face is the upper bore wall; with one it sits
    // behind the chamfer's outer edge.
    let bore_top = if c > 0.0 { c } else { t.min(g.hole_depth_m) };
    let bore_length = g.hole_depth_m - bore_top;

    for k in 0..n {
        // Facet normal direction φ_k: facet centres fall on ±x, ±y whenever N is a multiple
        // of 4, so contacts in those planes meet a facet centre, not a corner.
        let phi = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        let outward = Vector::new(phi.cos(), phi.sin(), 0.0);
        let tangent = Vector::new(-phi.sin(), phi.cos(), 0.0);
        // Local x = outward, y = tangent, z = bore axis.
        let facing = Rotation::from_mat3(&rapier3d_f64::math::Matrix::from_cols(
            outward,
            tangent,
            Vector::Z,
        ));

        if bore_length > 0.0 {
            let half_width = radius * half_angle.tan() * STAVE_OVERLAP;
            let centre = outward * (radius + 0.5 * t) + Vector::Z * (bore_top + 0.5 * bore_length);
            shapes.push((
                Pose::from_parts(centre, facing),
                SharedShape::cuboid(0.5 * t, half_width, 0.5 * bore_length),
            ));
        }

        if c > 0.0 {
            // 45° facet from (r, z) = (R, c) to (R + c, 0); the cuboid lies behind it, along
            // the inward normal (outward + z)/√2.
            let into_material = (outward + Vector::Z) * std::f64::consts::FRAC_1_SQRT_2;
            let along = (Vector::Z - outward) * std::f64::consts::FRAC_1_SQRT_2;
            let rot = Rotation::from_mat3(&rapier3d_f64::math::Matrix::from_cols(
                into_material,
                tangent,
                along,
            ));
            let half_width = (radius + c) * half_angle.tan() * STAVE_OVERLAP;
            let facet_mid = outward * (radius + 0.5 * c) + Vector::Z * (0.5 * c);
            shapes.push((
                Pose::from_parts(facet_mid + into_material * (0.5 * t), rot),
                SharedShape::cuboid(0.5 * t, half_width, 0.5 * c * std::f64::consts::SQRT_2),
            ));
        }

        let inner = radius + c;
        let outer = inner + TOP_RING_WIDTH_M;
        let half_width = outer * half_angle.tan() * STAVE_OVERLAP;
        let depth = bore_top.max(t);
        let centre = outward * (0.5 * (inner + outer)) + Vector::Z * (0.5 * depth);
        shapes.push((
            Pose::from_parts(centre, facing),
            SharedShape::cuboid(0.5 * TOP_RING_WIDTH_M, half_width, 0.5 * depth),
        ));
    }

    let plate_half = radius + t;
    shapes.push((
        Pose::from_translation(Vector::Z * (g.hole_depth_m + 0.5 * t)),
        SharedShape::cuboid(plate_half, plate_half, 0.5 * t),
    ));
    shapes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inside(shapes: &[(Pose, SharedShape)], p: Vector) -> bool {
        shapes.iter().any(|(pose, s)| s.contains_point(pose, p))
    }

    #[test]
    fn bore_is_open_to_its_radius_and_closed_beyond() {
        let g = GeometryConfig::default();
        let shapes = hole_shapes(&g);
        let r = 0.5 * g.hole_diameter_m;
        for k in 0..360 {
            let a = (k as f64).to_radians();
            let dir = Vector::new(a.cos(), a.sin(), 0.0);
            for z in [0.002, 0.015, 0.029] {
                // Open just inside the nominal radius (facets sit at R, corners beyond).
                assert!(
                    !inside(&shapes, dir * (r - 1e-6) + Vector::Z * z),
                    "{k}° z {z}"
                );
                // Solid beyond the facet corners R/cos(π/N).
                let corner = r / (std::f64::consts::PI / g.bore_staves as f64).cos();
                assert!(
                    inside(&shapes, dir * (corner + 1e-6) + Vector::Z * z),
                    "{k}° z {z}"
                );
            }
        }
    }

    #[test]
    fn chamfer_and_floor_are_where_configured() {
        let g = GeometryConfig::default();
        let shapes = hole_shapes(&g);
        let r = 0.5 * g.hole_diameter_m;
        let c = g.chamfer_m;
        // On the ±x facet centre: open just above the 45° line, solid just below it.
        let on_line = |u: f64| Vector::new(r + u, 0.0, c - u);
        for u in [0.1 * c, 0.5 * c, 0.9 * c] {
            assert!(!inside(&shapes, on_line(u) - Vector::Z * 2e-6));
            assert!(inside(&shapes, on_line(u) + Vector::Z * 2e-6));
        }
        // Top face at z = 0 outside the chamfer.
        assert!(inside(&shapes, Vector::new(r + c + 0.005, 0.0, 1e-6)));
        assert!(!inside(&shapes, Vector::new(r + c + 0.005, 0.0, -1e-6)));
        // Floor at the bore depth.
        assert!(!inside(&shapes, Vector::Z * (g.hole_depth_m - 1e-6)));
        assert!(inside(&shapes, Vector::Z * (g.hole_depth_m + 1e-6)));
    }
}

//! The hole block as a compound of N convex staves (docs/contact.md §4.3) and a floor plate, in
//! the hole frame {H} (origin at the entry centre, z down the bore axis, material at z > 0).
//!
//! Each stave is a prism whose inner profile, in the (radial, axial) plane at its azimuth, is
//! the bore wall (r = R, c ≤ z ≤ depth), the 45° chamfer from (R, c) to (R + c, 0) and the top
//! face (z = 0) out to R + c + 15 mm. A stave lies wholly on the material side of its own
//! facet planes, so however wide it is made tangentially it never reaches into the open
//! polygonal bore; it is made wide (and radially deep) on purpose: parry's EPA picks the
//! least-penetration direction, and a stave thinner than a rim penetration in any direction
//! gets a contact normal along that thin direction. With 0.6 mm-wide cuboid staves the tilted
//! peg's rim, crossing the chamfer-to-bore edge, got tangential normals and sat 1.4 mm inside
//! the wall for 0.2 s.

use rapier3d_f64::math::{Matrix, Pose, Rotation, Vector};
use rapier3d_f64::prelude::SharedShape;

use crate::config::GeometryConfig;

/// Width of the flat top surface around the chamfer, m: wide enough to catch a peg that
/// misses the hole by several millimetres.
pub(crate) const TOP_RING_WIDTH_M: f64 = 0.015;

/// Tangential half-width of every stave, m, at least: far above any contact penetration
/// (µm), so EPA never resolves a contact sideways (see the module doc).
const MIN_STAVE_HALF_WIDTH_M: f64 = 0.0015;

/// The compound's children, poses in {H}.
pub(crate) fn hole_shapes(g: &GeometryConfig) -> Vec<(Pose, SharedShape)> {
    let radius = 0.5 * g.hole_diameter_m;
    let n = g.bore_staves as usize;
    let c = g.chamfer_m;
    let depth = g.hole_depth_m;
    let outer = radius + c + TOP_RING_WIDTH_M;
    let half_angle = std::f64::consts::PI / n as f64;
    // Wide enough to close the gaps between neighbours at the outer radius.
    let half_width = (outer * half_angle.tan() * 1.05).max(MIN_STAVE_HALF_WIDTH_M);

    // The stave profile in its local frame: x radial (outward), y tangential, z axial.
    let profile: Vec<(f64, f64)> = if c > 0.0 {
        vec![
            (radius, c),
            (radius + c, 0.0),
            (outer, 0.0),
            (outer, depth),
            (radius, depth),
        ]
    } else {
        vec![(radius, 0.0), (outer, 0.0), (outer, depth), (radius, depth)]
    };
    let points: Vec<Vector> = profile
        .iter()
        .flat_map(|&(x, z)| {
            [
                Vector::new(x, -half_width, z),
                Vector::new(x, half_width, z),
            ]
        })
        .collect();
    let stave = SharedShape::convex_hull(&points)
        .expect("invariant: the stave profile is a non-degenerate convex prism");

    let mut shapes = Vec::with_capacity(n + 1);
    for k in 0..n {
        // Facet normal direction φ_k: facet centres fall on ±x, ±y whenever N is a multiple
        // of 4, so contacts in those planes meet a facet centre, not a corner.
        let phi = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        let outward = Vector::new(phi.cos(), phi.sin(), 0.0);
        let tangent = Vector::new(-phi.sin(), phi.cos(), 0.0);
        let facing = Rotation::from_mat3(&Matrix::from_cols(outward, tangent, Vector::Z));
        shapes.push((Pose::from_rotation(facing), stave.clone()));
    }

    let t = g.wall_thickness_m;
    shapes.push((
        Pose::from_translation(Vector::Z * (depth + 0.5 * t)),
        SharedShape::cuboid(outer, outer, 0.5 * t),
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

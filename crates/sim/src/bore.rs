//! Exact contact between the cylindrical peg and the round, chamfered bore
//! (`BoreDispatcher`), in place of the faceted stave compound; its contacts are solved by
//! `contact_solver.rs`.
//!
//! The hole block is a solid of revolution about the bore axis, so its signed distance at a
//! point is the 2D signed distance of the point's meridian coordinates (ρ, z) to the block's
//! profile polygon — exact, with no facets. The peg is a cylinder, whose signed distance is
//! closed-form. Between the two solids the deepest points of every contact region lie on one
//! of four circles:
//!
//! - the peg's two rim circles, tested against the block (a peg generator line's penetration
//!   into the bore wall, the chamfer cone or a flat face is a convex function along the line,
//!   so its maximum is at an end of the line: a rim point, or where the line leaves the face
//!   at a block edge);
//! - the block's two convex edge circles (bore wall to chamfer at z = c, chamfer to top face
//!   at z = 0), tested against the peg.
//!
//! Each circle is sampled at [`SAMPLES`] azimuths (fixed on the body the circle belongs to).
//! On a curved surface every sample closer than [`PATCH_M`] is a contact with its own exact
//! normal and manifold — the patch that carries a nearly conformal contact's load; a region
//! still apart gives its closest point (a local minimum refined by a parabola through its
//! neighbours) as one speculative contact within the prediction distance. Where a circle meets
//! a *flat* face (the top face, the floor, a peg end face) its samples join one manifold of
//! common normal, reduced to four spread points (`contact_solver.rs`), so a peg standing on
//! the floor rests like a box on a table.
//!
//! Why a patch and not one closest point per region: a 25.0 mm peg against a 25.1 mm bore is
//! nearly conformal, and the closest point (with its normal) swings around the bore by
//! offset/gap as the peg shifts sideways — under tens of newtons that is a tangential
//! stiffness F/gap ≈ 10⁶ N/m, which an explicit 1 ms step turns into a growing oscillation.
//! Fixed sample points turn only by offset/R.
//!
//! Frames: the bore collider's frame is the hole frame {H} (origin at the entry centre, z down
//! the bore axis, material at z > 0); the peg collider's frame is parry's cylinder frame (axis
//! y, origin at the centre).

use rapier3d_f64::math::{Pose, Vector};
use rapier3d_f64::parry::shape::Cylinder;

use crate::config::GeometryConfig;
use crate::hole::TOP_RING_WIDTH_M;

/// Azimuth samples per circle: 64 (5.6° apart); the parabola through the three samples
/// around a minimum puts it well inside a micrometre for the gaps and offsets of a fit.
pub(crate) const SAMPLES: usize = 64;

/// Samples of a curved surface closer than this are all contacts: the patch over which a
/// nearly conformal contact (a 25.0 mm peg in a 25.1 mm bore) carries its load, m. A single
/// closest-point contact would turn with the peg's sideways offset as offset/gap — a
/// tangential stiffness of F/gap that an explicit step cannot hold; a patch of fixed sample
/// points, each with its own exact normal, turns only as offset/R.
const PATCH_M: f64 = 2.0e-6;

/// A block edge point closer than this to the peg's rim (radially, inside an end face) is
/// left to the rim's own contacts, m: well above contact penetrations (µm), well below the
/// lateral errors at which a peg's end face really lands on the bore edge.
const CORNER_MARGIN_M: f64 = 1.0e-4;

/// Margin of the bounds that skip a whole circle, m: far above the rounding of a sample's
/// computed distance (~10⁻¹⁶ m), far below any contact distance.
const SKIP_BOUND_MARGIN_M: f64 = 1.0e-9;

/// The block's cross-section in the meridian half-plane (ρ ≥ 0, z down), material inside.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BoreProfile {
    /// Polygon vertices (ρ, z) in order; the segment from the last to the first closes it.
    vertices: Vec<(f64, f64)>,
    /// Whether segment i (from vertex i to i + 1) is a real surface (the two vertices on the
    /// axis bound a segment that is only the symmetry axis).
    surface: Vec<bool>,
    /// Whether segment i is flat (horizontal: the top face, the floor).
    flat: Vec<bool>,
    /// The convex edges of the block that a peg can touch: circles (radius, z).
    edges: Vec<(f64, f64)>,
    /// Segment i's end points and their differences, precomputed from `vertices`: the
    /// distance query runs for every sample of every circle in every step, and the wrap-around
    /// index and the differences are the same each time (the same numbers, so the same bits).
    segments: Vec<Segment>,
    /// The bore's radius and depth, m: all the block's material lies under the top face
    /// (z ≥ 0) and beyond the bore wall or under the floor (ρ ≥ R or z ≥ depth).
    bore_radius_m: f64,
    bore_depth_m: f64,
}

/// Segment i of the profile, from vertex i to vertex i + 1 (wrapping).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    a: (f64, f64),
    b: (f64, f64),
    /// `b − a`.
    e: (f64, f64),
    /// `|b − a|²`.
    len2: f64,
    /// Index of vertex b.
    next: usize,
    /// `(e.z, −e.ρ)/|e|`: the segment's normal up to orientation (fixed per query by the
    /// inside test), computed once instead of at every improvement of every query.
    normal: (f64, f64),
    /// The segment's bounding box grown by [`BOX_MARGIN_M`]: (ρ min, z min), (ρ max, z max).
    lo: (f64, f64),
    hi: (f64, f64),
}

/// Margin of a segment's bounding box, m: far above the rounding of a point computed on the
/// segment (~10⁻¹⁷ m at these coordinates), so every such point lies inside the grown box and
/// the box's distance bounds the segment's from below, rounding included.
const BOX_MARGIN_M: f64 = 1e-9;

/// Relative slack of that bound against the best distance so far: the bound and the segment's
/// computed distance² each carry a few ulps of rounding (10⁻¹⁵), so a segment skipped because
/// its bound exceeds the best by this much would have computed a distance² that is not
/// smaller than the best, and would not have changed the result.
const BOUND_SLACK: f64 = 1e-12;

/// A point's signed distance to the block (> 0 outside), the outward normal of the block at
/// the nearest surface point, and which feature that is.
#[derive(Debug, Clone, Copy)]
struct BlockDistance {
    sd: f64,
    /// Unit, (ρ, z) components.
    normal: (f64, f64),
    /// Segment index, or `segments + vertex index` for a vertex.
    feature: u32,
    /// The feature is a flat face's interior.
    flat: bool,
}

impl BoreProfile {
    /// The block of `g`: bore of radius D/2 and depth, 45° chamfer, top face, floor plate.
    pub(crate) fn new(g: &GeometryConfig) -> Self {
        let r = 0.5 * g.hole_diameter_m;
        let c = g.chamfer_m;
        let depth = g.hole_depth_m;
        let outer = r + c + TOP_RING_WIDTH_M;
        let bottom = depth + g.wall_thickness_m;
        let mut vertices = Vec::with_capacity(7);
        let mut edges = Vec::with_capacity(2);
        if c > 0.0 {
            vertices.extend([(r, c), (r + c, 0.0)]);
            edges.extend([(r, c), (r + c, 0.0)]);
        } else {
            vertices.push((r, 0.0));
            edges.push((r, 0.0));
        }
        vertices.extend([
            (outer, 0.0),
            (outer, bottom),
            (0.0, bottom),
            (0.0, depth),
            (r, depth),
        ]);
        let n = vertices.len();
        let mut surface = vec![true; n];
        let mut flat = vec![false; n];
        for i in 0..n {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            if a.0 == 0.0 && b.0 == 0.0 {
                surface[i] = false;
            }
            flat[i] = a.1 == b.1;
        }
        let segments = (0..n)
            .map(|i| {
                let next = (i + 1) % n;
                let (a, b) = (vertices[i], vertices[next]);
                let e = (b.0 - a.0, b.1 - a.1);
                let len2 = e.0 * e.0 + e.1 * e.1;
                let len = len2.sqrt();
                Segment {
                    a,
                    b,
                    e,
                    len2,
                    next,
                    normal: (e.1 / len, -e.0 / len),
                    lo: (a.0.min(b.0) - BOX_MARGIN_M, a.1.min(b.1) - BOX_MARGIN_M),
                    hi: (a.0.max(b.0) + BOX_MARGIN_M, a.1.max(b.1) + BOX_MARGIN_M),
                }
            })
            .collect();
        Self {
            vertices,
            surface,
            flat,
            edges,
            segments,
            bore_radius_m: r,
            bore_depth_m: depth,
        }
    }

    /// Half-width of the block and depth of its bottom face below the entry, m: its bounding
    /// box in {H} is `[−w, w]² × [0, bottom]`.
    pub(crate) fn extent(&self) -> (f64, f64) {
        let w = self.vertices.iter().map(|v| v.0).fold(0.0, f64::max);
        let bottom = self.vertices.iter().map(|v| v.1).fold(0.0, f64::max);
        (w, bottom)
    }

    /// Whether the block is surely farther than `limit` (> 0) from the point `p` ({H}), by a
    /// bound that needs no distance query: the material lies at z ≥ 0 and at ρ ≥ R or
    /// z ≥ depth, so a point more than `limit` above the top face, or inside the bore more than
    /// `limit` from the wall and the floor, is more than `limit` from it.
    fn surely_farther(&self, p: Vector, limit: f64) -> bool {
        if -p.z > limit {
            return true;
        }
        let inner = self.bore_radius_m - limit;
        p.z < self.bore_depth_m - limit && inner > 0.0 && p.x * p.x + p.y * p.y < inner * inner
    }

    /// Signed distance of (ρ, z) to the profile, with the block's outward normal there.
    fn distance(&self, rho: f64, z: f64) -> BlockDistance {
        let n = self.vertices.len();
        let mut best = f64::INFINITY;
        let mut best_point = (0.0, 0.0);
        let mut best_feature = 0u32;
        let mut best_flat = false;
        let mut best_segment_normal = None;
        let inside = self.is_inside(rho, z);
        for (i, seg) in self.segments.iter().enumerate() {
            if !self.surface[i] {
                continue;
            }
            // A segment whose bounding box is farther than the best so far cannot be nearer:
            // skipped without its division (it would not have replaced the best, so the
            // result is the same to the bit; the segments are still visited in order).
            let dr = (seg.lo.0 - rho).max(rho - seg.hi.0).max(0.0);
            let dz = (seg.lo.1 - z).max(z - seg.hi.1).max(0.0);
            if (dr * dr + dz * dz) * (1.0 - BOUND_SLACK) >= best {
                continue;
            }
            let (a, (ex, ez), len2) = (seg.a, seg.e, seg.len2);
            let t = (((rho - a.0) * ex + (z - a.1) * ez) / len2).clamp(0.0, 1.0);
            let q = (a.0 + t * ex, a.1 + t * ez);
            let d2 = (rho - q.0).powi(2) + (z - q.1).powi(2);
            if d2 < best {
                best = d2;
                best_point = q;
                if t > 0.0 && t < 1.0 {
                    best_feature = i as u32;
                    best_flat = self.flat[i];
                    // Outward normal of the segment: the polygon is clockwise in (ρ, z) with
                    // z down, so the outward side of a→b is (−ez, ex)/len rotated accordingly;
                    // fixed by the inside test below.
                    best_segment_normal = Some(seg.normal);
                } else {
                    let v = if t <= 0.0 { i } else { seg.next };
                    best_feature = (n + v) as u32;
                    best_flat = false;
                    best_segment_normal = None;
                }
            }
        }
        let d = best.sqrt();
        let sd = if inside { -d } else { d };
        let normal = match best_segment_normal {
            Some((nr, nz)) => {
                // Orient outward: from the surface point, a step along the normal leaves the
                // material. Decide with the sign of the offset where it is not tiny.
                let (dr, dz) = (rho - best_point.0, z - best_point.1);
                let along = dr * nr + dz * nz;
                let outward_guess = if d > 1e-12 {
                    if inside { -along } else { along }
                } else {
                    self.outward_sign(best_point, (nr, nz))
                };
                if outward_guess >= 0.0 {
                    (nr, nz)
                } else {
                    (-nr, -nz)
                }
            }
            None => {
                let (dr, dz) = (rho - best_point.0, z - best_point.1);
                if d > 1e-15 {
                    let s = if inside { -1.0 } else { 1.0 };
                    (s * dr / d, s * dz / d)
                } else {
                    (0.0, -1.0)
                }
            }
        };
        BlockDistance {
            sd,
            normal,
            feature: best_feature,
            flat: best_flat,
        }
    }

    /// +1 if stepping from `point` along `normal` leaves the material, else −1.
    fn outward_sign(&self, point: (f64, f64), normal: (f64, f64)) -> f64 {
        let h = 1e-7;
        let probe = (point.0 + h * normal.0, point.1 + h * normal.1);
        if self.is_inside(probe.0, probe.1) {
            -1.0
        } else {
            1.0
        }
    }

    /// Crossing-number test of (ρ, z) against the polygon (the axis segment counts: it closes
    /// the polygon).
    fn is_inside(&self, rho: f64, z: f64) -> bool {
        let mut inside = false;
        for &Segment { a, b, lo, hi, .. } in &self.segments {
            if (a.1 > z) != (b.1 > z) {
                // The crossing's ρ lies within the segment's ρ span (to rounding, far inside
                // the box's margin): outside the box the comparison is decided without it.
                let left = if rho < lo.0 {
                    true
                } else if rho > hi.0 {
                    false
                } else {
                    rho < a.0 + (z - a.1) * (b.0 - a.0) / (b.1 - a.1)
                };
                if left {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Signed distance of a 3D point in {H} to the block, the block's outward normal there
    /// (3D, unit) and the feature.
    fn distance_3d(&self, p: Vector) -> (f64, Vector, u32, bool) {
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        let radial = if rho > 1e-12 {
            Vector::new(p.x / rho, p.y / rho, 0.0)
        } else {
            Vector::X
        };
        let d = self.distance(rho, p.z);
        let normal = radial * d.normal.0 + Vector::Z * d.normal.1;
        (d.sd, normal, d.feature, d.flat)
    }
}

/// The peg's signed distance (parry's cylinder: axis y, origin at the centre).
trait PegDistance {
    /// Signed distance of a point in the cylinder frame (axis y), the cylinder's outward
    /// normal there, the feature (0 side, 1 top cap, 2 bottom cap, 3 rim) and whether it is a
    /// flat cap's interior.
    fn distance(&self, q: Vector) -> (f64, Vector, u32, bool);
}

impl PegDistance for Cylinder {
    fn distance(&self, q: Vector) -> (f64, Vector, u32, bool) {
        let rho = (q.x * q.x + q.z * q.z).sqrt();
        let radial = if rho > 1e-12 {
            Vector::new(q.x / rho, 0.0, q.z / rho)
        } else {
            Vector::X
        };
        let axial = if q.y >= 0.0 { Vector::Y } else { -Vector::Y };
        let cap = if q.y >= 0.0 { 1 } else { 2 };
        let dr = rho - self.radius;
        let da = q.y.abs() - self.half_height;
        if dr <= 0.0 && da <= 0.0 {
            if dr > da {
                (dr, radial, 0, false)
            } else {
                (da, axial, cap, true)
            }
        } else if dr > 0.0 && da > 0.0 {
            let d = (dr * dr + da * da).sqrt();
            (d, (radial * dr + axial * da) / d, 3, false)
        } else if dr > 0.0 {
            (dr, radial, 0, false)
        } else {
            (da, axial, cap, true)
        }
    }
}

/// One contact in the collider frames: point on the peg (peg frame), point on the block
/// ({H}), the normal from the peg toward the block (peg frame), the signed distance, and the
/// key that groups it into a manifold.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BoreContact {
    pub(crate) on_peg: Vector,
    pub(crate) on_block: Vector,
    pub(crate) normal_on_peg: Vector,
    pub(crate) dist: f64,
    /// (circle, feature): circles 0–1 are the peg rims, 2.. the block edges.
    pub(crate) key: (u32, u32),
    /// Part of a flat-face group (one manifold for the group).
    pub(crate) flat: bool,
}

/// The bore's contact generator: the peg's contacts with the block at a pose, for
/// `contact_solver.rs` (and the clearance check of a teleport).
#[derive(Debug, Clone)]
pub(crate) struct BoreDispatcher {
    profile: BoreProfile,
    /// (cos, sin) of each sample azimuth [`angle`]`(k)`: every step evaluates all four circles
    /// at these fixed azimuths, so the trigonometry is done once.
    azimuths: [(f64, f64); SAMPLES],
}

impl BoreDispatcher {
    pub(crate) fn new(profile: BoreProfile) -> Self {
        Self {
            profile,
            azimuths: std::array::from_fn(|k| (angle(k).cos(), angle(k).sin())),
        }
    }

    /// All contacts between the peg at `bore_from_peg` and the block, within `prediction`.
    pub(crate) fn contacts(
        &self,
        peg: Cylinder,
        bore_from_peg: &Pose,
        prediction: f64,
        out: &mut Vec<BoreContact>,
    ) {
        out.clear();
        let axis = bore_from_peg.rotation * Vector::Y;
        let (e1, e2) = orthonormal_pair(axis);
        let centre = bore_from_peg.translation;
        let peg_from_bore = bore_from_peg.inverse();
        let mut samples = [(0.0f64, Vector::ZERO, Vector::ZERO, 0u32, false); SAMPLES];

        // Peg rims against the block.
        for (circle, sign) in [(0u32, 1.0), (1u32, -1.0)] {
            let rim_centre = centre + axis * (sign * peg.half_height);
            // A signed distance is 1-Lipschitz: no point of the rim comes closer than the
            // centre's distance less the radius, so a rim that far is skipped unsampled.
            if self.profile.distance_3d(rim_centre).0 - peg.radius >= prediction {
                continue;
            }
            let point_at = |(cos, sin): (f64, f64)| rim_centre + (e1 * cos + e2 * sin) * peg.radius;
            let point = |phi: f64| point_at((phi.cos(), phi.sin()));
            let sample_at = |k: usize| {
                let p = point_at(self.azimuths[k]);
                let (sd, n, f, flat) = self.profile.distance_3d(p);
                (sd, p, n, f, flat)
            };
            // A sample surely beyond the prediction is no contact: its distance is left
            // unqueried (∞), and `collect` queries it only where a neighbour's refinement
            // reads it, so the contacts are the same to the bit. In the bore this skips the
            // side away from the wall; above the block, a rim hovering over the face.
            let limit = prediction + SKIP_BOUND_MARGIN_M;
            for (k, s) in samples.iter_mut().enumerate() {
                let p = point_at(self.azimuths[k]);
                *s = if self.profile.surely_farther(p, limit) {
                    (f64::INFINITY, p, Vector::ZERO, 0, false)
                } else {
                    sample_at(k)
                };
            }
            let make = |sd: f64, p: Vector, n: Vector, f: u32, flat: bool| BoreContact {
                on_peg: peg_from_bore.transform_point(p),
                on_block: p - n * sd,
                normal_on_peg: peg_from_bore.rotation * (-n),
                dist: sd,
                key: (circle, f),
                flat,
            };
            collect(
                &samples,
                prediction,
                out,
                |phi| {
                    let p = point(phi);
                    let (sd, n, f, flat) = self.profile.distance_3d(p);
                    (sd, p, n, f, flat)
                },
                |k| sample_at(k).0,
                make,
            );
        }

        // Block edges against the peg.
        for (index, &(radius, z)) in self.profile.edges.iter().enumerate() {
            let circle = 2 + index as u32;
            // As for the rims: the edge circle's centre on the bore axis bounds it.
            let centre_in_peg = peg_from_bore.transform_point(Vector::new(0.0, 0.0, z));
            if peg.distance(centre_in_peg).0 - radius >= prediction {
                continue;
            }
            // A circle around the peg (the bore's upper edge while the peg is in the bore) is
            // no nearer than its radius projected across the peg's axis less its centre's
            // distance from that axis and the peg's radius: the cylinder's signed distance is
            // at least a point's distance from the axis less the radius, and a point of the
            // circle is at least R·|cos θ| from the axis less the centre's offset (θ the tilt
            // between peg and bore). Beyond the prediction, none of its samples would be a
            // contact, so skipping it changes nothing.
            let centre_from_axis = {
                let rel = Vector::new(0.0, 0.0, z) - centre;
                (rel - axis * rel.dot(axis)).length()
            };
            if radius * axis.z.abs() - centre_from_axis - peg.radius
                >= prediction + SKIP_BOUND_MARGIN_M
            {
                continue;
            }
            let eval_at = |(cos, sin): (f64, f64)| {
                let q = Vector::new(radius * cos, radius * sin, z);
                let q_peg = peg_from_bore.transform_point(q);
                let (sd, n, f, flat) = peg.distance(q_peg);
                // An edge point at the peg's rim corner: edge against edge, whose contact
                // the rim samples give (their normal runs from the block's edge to the rim).
                // Taken here it would meet the end face and hold the peg on the bore edge
                // like a step.
                let radial = (q_peg.x * q_peg.x + q_peg.z * q_peg.z).sqrt();
                if flat && radial > peg.radius - CORNER_MARGIN_M {
                    return (f64::INFINITY, q, n, f, flat);
                }
                (sd, q, n, f, flat)
            };
            let eval = |phi: f64| eval_at((phi.cos(), phi.sin()));
            // As for the rims, a sample surely beyond the prediction is left unqueried (∞): the
            // cylinder's signed distance is at least a point's distance from the axis less the
            // radius, and at least its distance along the axis from the centre less the half
            // length; both are had without the transform into the peg's frame.
            let limit = prediction + SKIP_BOUND_MARGIN_M;
            let (radial_limit, axial_limit) = (peg.radius + limit, peg.half_height + limit);
            for (s, &azimuth) in samples.iter_mut().zip(&self.azimuths) {
                let q = Vector::new(radius * azimuth.0, radius * azimuth.1, z);
                let rel = q - centre;
                let along = rel.dot(axis);
                let across2 = rel.length_squared() - along * along;
                *s = if along.abs() > axial_limit || across2 > radial_limit * radial_limit {
                    (f64::INFINITY, q, Vector::ZERO, 0, false)
                } else {
                    eval_at(azimuth)
                };
            }
            let make = |sd: f64, q: Vector, n: Vector, f: u32, flat: bool| {
                let q_peg = peg_from_bore.transform_point(q);
                BoreContact {
                    on_peg: q_peg - n * sd,
                    on_block: q,
                    normal_on_peg: n,
                    dist: sd,
                    key: (circle, f),
                    flat,
                }
            };
            collect(
                &samples,
                prediction,
                out,
                eval,
                |k| eval_at(self.azimuths[k]).0,
                make,
            );
        }
    }

    /// The deepest penetration of the peg at `bore_from_peg` (≥ 0; 0 when clear).
    pub(crate) fn penetration(&self, peg: &Cylinder, bore_from_peg: &Pose) -> f64 {
        let mut out = Vec::new();
        self.contacts(*peg, bore_from_peg, 0.0, &mut out);
        out.iter().map(|c| -c.dist).fold(0.0, f64::max)
    }
}

fn angle(k: usize) -> f64 {
    2.0 * std::f64::consts::PI * k as f64 / SAMPLES as f64
}

/// Two unit vectors completing `axis` to an orthonormal frame.
fn orthonormal_pair(axis: Vector) -> (Vector, Vector) {
    let helper = if axis.x.abs() < 0.9 {
        Vector::X
    } else {
        Vector::Y
    };
    let e1 = axis.cross(helper).normalize();
    let e2 = axis.cross(e1);
    (e1, e2)
}

type Sampled = (f64, Vector, Vector, u32, bool);

/// Turns a circle's samples into contacts: every sample on a flat face within `prediction`
/// (one manifold per face); on a curved surface every sample closer than [`PATCH_M`] (the
/// contact patch, each point with its own exact normal); and where a curved region is still
/// apart, its refined closest point as one speculative contact within `prediction`.
///
/// A sample whose distance is ∞ may be one left unqueried (surely beyond the prediction):
/// where a neighbour's refinement reads it, `sample_sd(k)` gives sample k's distance as its
/// query would have.
fn collect(
    samples: &[Sampled; SAMPLES],
    prediction: f64,
    out: &mut Vec<BoreContact>,
    eval: impl Fn(f64) -> Sampled,
    sample_sd: impl Fn(usize) -> f64,
    make: impl Fn(f64, Vector, Vector, u32, bool) -> BoreContact,
) {
    let neighbour = |k: usize| {
        let sd = samples[k].0;
        if sd == f64::INFINITY {
            sample_sd(k)
        } else {
            sd
        }
    };
    let step = 2.0 * std::f64::consts::PI / SAMPLES as f64;
    for (k, &sample) in samples.iter().enumerate() {
        let (sd, p, n, f, flat) = sample;
        if sd >= prediction {
            continue;
        }
        if flat {
            out.push(make(sd, p, n, f, true));
            continue;
        }
        if sd < PATCH_M {
            out.push(make(sd, p, n, f, false));
            continue;
        }
        let prev = neighbour((k + SAMPLES - 1) % SAMPLES);
        let next = neighbour((k + 1) % SAMPLES);
        if !(sd <= prev && sd < next) {
            continue;
        }
        // Parabola through the three samples: the minimum's offset in steps.
        let curvature = prev - 2.0 * sd + next;
        let offset = if curvature > 0.0 {
            (0.5 * (prev - next) / curvature).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let refined = eval(angle(k) + offset * step);
        let (sd, p, n, f, flat) = if refined.0 <= sd { refined } else { sample };
        if sd < prediction && !flat {
            out.push(make(sd, p, n, f, false));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> (GeometryConfig, BoreProfile) {
        let g = GeometryConfig::default();
        let p = BoreProfile::new(&g);
        (g, p)
    }

    #[test]
    fn block_distance_is_exact_on_each_face() {
        let (g, p) = profile();
        let r = 0.5 * g.hole_diameter_m;
        let c = g.chamfer_m;
        // Bore wall: 10 µm inside the bore is 10 µm outside the material, normal inward.
        let d = p.distance(r - 10e-6, 0.015);
        assert!((d.sd - 10e-6).abs() < 1e-12, "{}", d.sd);
        assert!((d.normal.0 + 1.0).abs() < 1e-12 && d.normal.1.abs() < 1e-12);
        // 5 µm into the wall.
        let d = p.distance(r + 5e-6, 0.015);
        assert!((d.sd + 5e-6).abs() < 1e-12, "{}", d.sd);
        // Chamfer: on the 45° line, 3 µm up-and-inward off it.
        let u = 0.5 * c;
        let s = 3e-6 / 2f64.sqrt();
        let d = p.distance(r + u - s, c - u - s);
        assert!((d.sd - 3e-6).abs() < 1e-12, "{}", d.sd);
        let k = -1.0 / 2f64.sqrt();
        assert!((d.normal.0 - k).abs() < 1e-9 && (d.normal.1 - k).abs() < 1e-9);
        // Top face: 2 µm above it, normal up (−z).
        let d = p.distance(r + c + 0.005, -2e-6);
        assert!((d.sd - 2e-6).abs() < 1e-12 && d.flat);
        assert!((d.normal.1 + 1.0).abs() < 1e-12);
        // Floor: 4 µm above it near the axis (the axis is not a surface).
        let d = p.distance(1e-4, g.hole_depth_m - 4e-6);
        assert!((d.sd - 4e-6).abs() < 1e-12 && d.flat, "{}", d.sd);
        // The edge between wall and chamfer is a vertex feature.
        let d = p.distance(r - 1e-6, c - 1e-6);
        assert!(!d.flat);
        assert!((d.sd - 2f64.sqrt() * 1e-6).abs() < 1e-12, "{}", d.sd);
    }

    #[test]
    fn cylinder_distance_is_exact() {
        let peg = Cylinder::new(0.03, 0.0125);
        let (sd, n, f, flat) = peg.distance(Vector::new(0.0126, 0.0, 0.0));
        assert!((sd - 1e-4).abs() < 1e-12 && n == Vector::X && f == 0 && !flat);
        let (sd, n, _, flat) = peg.distance(Vector::new(0.001, -0.03 + 2e-6, 0.0));
        assert!((sd + 2e-6).abs() < 1e-12 && n == -Vector::Y && flat);
        let (sd, _, f, _) = peg.distance(Vector::new(0.0125 + 3e-6, 0.03 + 4e-6, 0.0));
        assert!((sd - 5e-6).abs() < 1e-12 && f == 3);
    }

    /// The peg (axis along {H} z) at `offset` from the bore axis, its tip `depth` below the
    /// entry, tilted by `tilt` about {H} y: the pose of the cylinder in {H}.
    fn peg_pose(g: &GeometryConfig, depth: f64, offset: f64, tilt: f64) -> Pose {
        let half = 0.5 * g.peg_length_m;
        // Cylinder y → {H} z (down), then tilt about y.
        let down =
            rapier3d_f64::math::Rotation::from_axis_angle(Vector::X, std::f64::consts::FRAC_PI_2);
        let tilt_rot = rapier3d_f64::math::Rotation::from_axis_angle(Vector::Y, tilt);
        let rotation = tilt_rot * down;
        let axis = rotation * Vector::Y;
        let tip = Vector::new(offset, 0.0, depth);
        Pose::from_parts(tip - axis * half, rotation)
    }

    #[test]
    fn centred_peg_in_the_bore_has_no_contact_and_an_offset_one_touches_once() {
        let (g, p) = profile();
        let shape = Cylinder::new(0.5 * g.peg_length_m, 0.5 * g.peg_diameter_m);
        let d = BoreDispatcher::new(p);
        let gap = 0.5 * (g.hole_diameter_m - g.peg_diameter_m);
        assert_eq!(d.penetration(&shape, &peg_pose(&g, 0.01, 0.0, 0.0)), 0.0);
        // Pushed 10 µm past the gap into the +x wall: rim and edge see the same 10 µm.
        let pose = peg_pose(&g, 0.01, gap + 10e-6, 0.0);
        let pen = d.penetration(&shape, &pose);
        assert!((pen - 10e-6).abs() < 1e-8, "{pen}");
        let peg = shape;
        let mut out = Vec::new();
        d.contacts(peg, &pose, 1e-5, &mut out);
        // The tip rim against the wall and the bore edge against the side: each a patch of
        // sample points around +x, the deepest 10 µm in, every normal the exact wall normal
        // at its own point.
        for rim in [true, false] {
            let group: Vec<_> = out.iter().filter(|c| (c.key.0 < 2) == rim).collect();
            assert!(group.len() >= 3, "{out:?}");
            let deepest = group
                .iter()
                .min_by(|a, b| a.dist.total_cmp(&b.dist))
                .expect("non-empty");
            assert!((deepest.dist + 10e-6).abs() < 1e-7, "{deepest:?}");
            for c in &group {
                assert!(c.dist < PATCH_M, "{c:?}");
                let n_in_h = pose.rotation * c.normal_on_peg;
                // The wall's normal at a rim point; the peg's at an edge point.
                let exact = if rim {
                    pose.rotation.inverse()
                        * Vector::new(c.on_block.x, c.on_block.y, 0.0).normalize()
                } else {
                    Vector::new(c.on_peg.x, 0.0, c.on_peg.z).normalize()
                };
                assert!((c.normal_on_peg - exact).length() < 1e-6, "{c:?}");
                assert!(n_in_h.x > 0.75, "{n_in_h:?}");
            }
        }
    }

    #[test]
    fn two_point_contact_of_a_tilted_peg_is_where_geometry_puts_it() {
        let (g, p) = profile();
        let shape = Cylinder::new(0.5 * g.peg_length_m, 0.5 * g.peg_diameter_m);
        let d = BoreDispatcher::new(p);
        let peg = shape;
        let (r, big_r, c) = (shape.radius, 0.5 * g.hole_diameter_m, g.chamfer_m);
        for ell in [0.004, 0.008, 0.012] {
            // ℓ sinθ + d cosθ = D (Whitney): tip rim on the +x wall, side on the −x edge.
            let mut theta = 0.0f64;
            for _ in 0..30 {
                let f = ell * theta.sin() + 2.0 * r * theta.cos() - 2.0 * big_r;
                theta -= f / (ell * theta.cos() - 2.0 * r * theta.sin());
            }
            let tip_x = big_r - r * theta.cos();
            let tip_z = c - r * theta.sin() + ell * theta.cos();
            let pose = peg_pose(&g, tip_z, tip_x, theta);
            let mut out = Vec::new();
            d.contacts(peg, &pose, 1e-6, &mut out);
            let deepest = |rim: bool| {
                *out.iter()
                    .filter(|c| (c.key.0 < 2) == rim)
                    .min_by(|a, b| a.dist.total_cmp(&b.dist))
                    .expect("a contact of each kind")
            };
            let (rim, edge) = (deepest(true), deepest(false));
            // Both touch at once: the deepest samples sit within the sampling error of zero.
            for c in [&rim, &edge] {
                assert!(c.dist.abs() < 1e-7, "ℓ {ell}: {c:?}");
            }
            let rim = [rim];
            let edge = [edge];
            // The wall pushes the tip toward −x, the edge pushes the side toward +x.
            let n_rim = pose.rotation * rim[0].normal_on_peg;
            assert!((n_rim - Vector::X).length() < 1e-6, "{n_rim:?}");
            let n_edge = pose.rotation * edge[0].normal_on_peg;
            assert!(n_edge.x < -0.99, "{n_edge:?}");
        }
    }

    /// Regression: the tip's rim sliding over the wall-to-chamfer edge met the end face there
    /// (edge point inside the cap by less than inside the side) and the axial normal held the
    /// peg on the edge like a step: 35 % of a default sweep jammed at 3.7 mm.
    #[test]
    fn rim_on_the_bore_edge_is_not_held_by_an_end_face_contact() {
        let (g, p) = profile();
        let shape = Cylinder::new(0.5 * g.peg_length_m, 0.5 * g.peg_diameter_m);
        let d = BoreDispatcher::new(p);
        let peg = shape;
        let big_r = 0.5 * g.hole_diameter_m;
        // The tip's +x rim corner just past the edge circle at z = c: the edge point sits
        // 0.3 µm inside the side and 0.1 µm inside the end face.
        let pose = peg_pose(&g, g.chamfer_m + 0.1e-6, big_r - shape.radius + 0.3e-6, 0.0);
        let mut out = Vec::new();
        d.contacts(peg, &pose, 5e-5, &mut out);
        assert!(!out.is_empty());
        for c in &out {
            let axial = (c.normal_on_peg.dot(Vector::Y)).abs();
            assert!(axial < 0.9, "end-face contact at the rim corner: {c:?}");
        }
        // A peg landing flat on the edge, 1 mm off the axis, still stands on its end face.
        let pose = peg_pose(&g, g.chamfer_m - 1e-6, big_r - shape.radius + 1e-3, 0.0);
        d.contacts(peg, &pose, 5e-5, &mut out);
        assert!(
            out.iter()
                .any(|c| c.flat && c.normal_on_peg.dot(Vector::Y) > 0.99),
            "{out:?}"
        );
    }
}

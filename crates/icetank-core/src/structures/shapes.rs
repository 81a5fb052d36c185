//! Parametric structures in body coordinates: the reference point is the origin, x is the
//! towing direction, z up, z = 0 the waterline of the structure as placed.

use super::mesh::{MeshIssue, TriMesh};
use crate::math::{Real, Vec3};
use std::f64::consts::PI;

/// Builds a closed mesh from stacked closed contours (all with the same point count,
/// counter-clockwise seen from above), capping the lowest and highest by fans around their
/// centroids.
fn loft(contours: &[Vec<Vec3>]) -> TriMesh {
    let m = contours[0].len();
    let mut vertices: Vec<Vec3> = contours.iter().flatten().copied().collect();
    let mut tris = Vec::new();
    for (l, _) in contours.iter().enumerate().take(contours.len() - 1) {
        for k in 0..m {
            let a = (l * m + k) as u32;
            let b = (l * m + (k + 1) % m) as u32;
            let c = a + m as u32;
            let d = b + m as u32;
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    for (l, flip) in [(0usize, true), (contours.len() - 1, false)] {
        let centre = contours[l].iter().copied().sum::<Vec3>() / m as Real;
        let ci = vertices.len() as u32;
        vertices.push(centre);
        for k in 0..m {
            let a = (l * m + k) as u32;
            let b = (l * m + (k + 1) % m) as u32;
            tris.push(if flip { [ci, b, a] } else { [ci, a, b] });
        }
    }
    let (mesh, issues) = TriMesh::from_indexed(vertices, tris);
    debug_assert!(issues.iter().all(|i| matches!(i, MeshIssue::InvertedNormals)), "{issues:?}");
    mesh
}

/// Vertical cylinder of `diameter`, from z = `bottom` to z = `top`, with `facets` sides.
pub fn cylinder(diameter: Real, bottom: Real, top: Real, facets: usize) -> TriMesh {
    let r = 0.5 * diameter;
    let ring = |z: Real| -> Vec<Vec3> {
        (0..facets)
            .map(|k| {
                let a = 2.0 * PI * k as Real / facets as Real;
                Vec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    };
    loft(&[ring(bottom), ring(top)])
}

/// Box with half-extents `half` centred at `centre`.
pub fn cuboid(centre: Vec3, half: Vec3) -> TriMesh {
    let ring = |z: Real| -> Vec<Vec3> {
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(sx, sy)| centre + Vec3::new(sx * half.x, sy * half.y, z))
            .collect()
    };
    loft(&[ring(-half.z), ring(half.z)])
}

/// Inclined plate facing +x: `width` across (y), `length` along the slope, `thickness`,
/// `angle` (degrees) between the plate and the undisturbed ice surface ahead (SPEC §3: 120° is
/// a 60° slope whose lower edge leads, so the ice rides up). `submerged` is the length along
/// the slope below the waterline. The reference point is where the front face crosses the
/// waterline on the centre line.
pub fn inclined_plate(width: Real, length: Real, thickness: Real, angle_deg: Real, submerged: Real) -> TriMesh {
    let slope = (180.0 - angle_deg).to_radians();
    // Up the slope, and the front-face normal.
    let up = Vec3::new(-slope.cos(), 0.0, slope.sin());
    let normal = Vec3::new(slope.sin(), 0.0, slope.cos());
    let corner = |s: Real, y: Real, t: Real| up * s + Vec3::Y * y - normal * t;
    let ring = |y: Real| -> Vec<Vec3> {
        vec![
            corner(-submerged, y, 0.0),
            corner(length - submerged, y, 0.0),
            corner(length - submerged, y, thickness),
            corner(-submerged, y, thickness),
        ]
    };
    // Contours stacked along −y so the loft's orientation logic still sees a closed body.
    loft(&[ring(0.5 * width), ring(-0.5 * width)])
}

/// Parameters of the new Wass bow (paper Table 6).
#[derive(Clone, Copy, Debug)]
pub struct WassBow {
    /// Waterline length from the stem aft, m.
    pub length: Real,
    /// Breadth at the front shoulder and at the aft end, m.
    pub breadth_front: Real,
    pub breadth_back: Real,
    /// Keel to deck, m.
    pub depth: Real,
    pub draft: Real,
    /// Stem angle φ from the horizontal, degrees.
    pub stem_angle: Real,
    /// Waterline angle α between the front waterline and the centre line, degrees.
    pub waterline_angle: Real,
    /// Drift (flare) angle β between the side shell and the horizontal in a transverse
    /// section, degrees.
    pub drift_angle: Real,
}

impl WassBow {
    pub fn paper() -> Self {
        WassBow {
            length: 0.96,
            breadth_front: 0.40,
            breadth_back: 0.46,
            depth: 0.30,
            draft: 0.18,
            stem_angle: 24.0,
            waterline_angle: 84.0,
            drift_angle: 52.0,
        }
    }

    /// The hull as a loft of horizontal sections (docs/structures.md). At height z above the
    /// waterline: the stem point sits at x = z / tan φ (a straight raked stem through the
    /// origin); the half-breadth is b(z) = B/2 + z / tan β at the shoulder and at the aft end
    /// (flared sides); the front waterline runs from the stem at angle α to the centre line
    /// out to the shoulder; the sides run straight from the shoulder to x = −L. Sections are
    /// taken every ~1 cm from the keel (z = −T) to the deck (z = D − T).
    pub fn mesh(&self) -> TriMesh {
        let tan_phi = self.stem_angle.to_radians().tan();
        let tan_alpha = self.waterline_angle.to_radians().tan();
        let tan_beta = self.drift_angle.to_radians().tan();
        let (bottom, top) = (-self.draft, self.depth - self.draft);
        let levels = ((top - bottom) / 0.01).ceil().max(2.0) as usize;
        let per_front = 8usize;
        let per_side = 12usize;
        let section = |z: Real| -> Vec<Vec3> {
            let stem = z / tan_phi;
            let bf = (0.5 * self.breadth_front + z / tan_beta).max(0.01);
            let bb = (0.5 * self.breadth_back + z / tan_beta).max(0.01);
            let shoulder = stem - bf / tan_alpha;
            let mut half: Vec<(Real, Real)> = Vec::new();
            for k in 0..per_front {
                let t = k as Real / per_front as Real;
                half.push((stem + (shoulder - stem) * t, bf * t));
            }
            for k in 0..=per_side {
                let t = k as Real / per_side as Real;
                half.push((shoulder + (-self.length - shoulder) * t, bf + (bb - bf) * t));
            }
            // Counter-clockwise from above: starboard (−y) forward to the stem, then port aft.
            let mut ring: Vec<Vec3> = half.iter().rev().map(|&(x, y)| Vec3::new(x, -y, z)).collect();
            ring.pop();
            ring.extend(half.iter().map(|&(x, y)| Vec3::new(x, y, z)));
            // The aft end closes straight across; rotate so the ring runs counter-clockwise.
            ring.reverse();
            ring
        };
        let contours: Vec<Vec<Vec3>> =
            (0..=levels).map(|l| section(bottom + (top - bottom) * l as Real / levels as Real)).collect();
        loft(&contours)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parametric_meshes_are_closed_with_the_right_volume() {
        let c = cylinder(0.2, -0.1, 0.1, 256);
        assert!(c.closed);
        let exact = PI * 0.01 * 0.2;
        assert!((c.signed_volume() / exact - 1.0).abs() < 1e-3);
        let b = cuboid(Vec3::ZERO, Vec3::new(0.1, 0.2, 0.3));
        assert!(b.closed);
        assert!((b.signed_volume() - 0.2 * 0.4 * 0.6).abs() < 1e-12);
        let p = inclined_plate(0.4, 0.6, 0.02, 120.0, 0.2);
        assert!(p.closed);
        assert!((p.signed_volume() - 0.4 * 0.6 * 0.02).abs() < 1e-9);
        let w = WassBow::paper().mesh();
        assert!(w.closed);
        let (lo, hi) = w.bounds();
        assert!((lo.z + 0.18).abs() < 1e-12 && (hi.z - 0.12).abs() < 1e-12);
        assert!((lo.x + 0.96).abs() < 1e-9);
        assert!(w.signed_volume() > 0.0);
    }

    #[test]
    fn plate_front_faces_the_ice_at_sixty_degrees() {
        let p = inclined_plate(0.4, 0.6, 0.02, 120.0, 0.2);
        // The largest face pointing forward has normal (sin 60°, 0, cos 60°).
        let best = p.normals.iter().cloned().fold(Vec3::ZERO, |a, n| if n.x > a.x { n } else { a });
        assert!((best - Vec3::new(60f64.to_radians().sin(), 0.0, 0.5)).length() < 1e-9, "{best}");
    }
}

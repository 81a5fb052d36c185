//! Pure geometry of contacts, `[operation]_[shape]_[shape]`.

use crate::math::{Real, Vec3};

/// Overlap of spheres A and B: (δ > 0, unit normal from A to B, centre distance).
#[inline]
pub fn contact_sphere_sphere(pa: Vec3, ra: Real, pb: Vec3, rb: Real) -> Option<(Real, Vec3, Real)> {
    let d = pb - pa;
    let dist2 = d.length_squared();
    let reach = ra + rb;
    if dist2 >= reach * reach || dist2 == 0.0 {
        return None;
    }
    let dist = dist2.sqrt();
    Some((reach - dist, d / dist, dist))
}

/// Overlap of a sphere with the half-space behind a plane through `point` with unit outward
/// `normal`: (δ > 0, signed centre distance).
#[inline]
pub fn contact_sphere_plane(p: Vec3, r: Real, point: Vec3, normal: Vec3) -> Option<(Real, Real)> {
    let d = (p - point).dot(normal);
    if d >= r { None } else { Some((r - d, d)) }
}

/// Where on a triangle its closest point to a query lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TriangleFeature {
    /// Inside the face.
    Face,
    /// On edge k, from vertex k to vertex (k+1) % 3.
    Edge(u8),
    /// At vertex k.
    Vertex(u8),
}

/// Closest point of triangle (a, b, c) to p and its feature (Ericson, Real-Time Collision
/// Detection §5.1.5, by Voronoi regions). Hand-written: it is twenty lines, and the feature is
/// what the no-double-counting rule of SPEC §2.5 needs.
pub fn closest_point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, TriangleFeature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, TriangleFeature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, TriangleFeature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, TriangleFeature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, TriangleFeature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        // Edge from c to a is edge 2.
        return (a + ac * w, TriangleFeature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, TriangleFeature::Edge(1));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, TriangleFeature::Face)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_of_unit_triangle() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let f = |p: Vec3| closest_point_triangle(p, a, b, c);
        assert_eq!(f(Vec3::new(0.2, 0.2, 1.0)).1, TriangleFeature::Face);
        assert!((f(Vec3::new(0.2, 0.2, 1.0)).0 - Vec3::new(0.2, 0.2, 0.0)).length() < 1e-15);
        assert_eq!(f(Vec3::new(-1.0, -1.0, 0.0)).1, TriangleFeature::Vertex(0));
        assert_eq!(f(Vec3::new(2.0, -0.1, 0.0)).1, TriangleFeature::Vertex(1));
        assert_eq!(f(Vec3::new(-0.1, 2.0, 0.0)).1, TriangleFeature::Vertex(2));
        assert_eq!(f(Vec3::new(0.5, -1.0, 0.0)).1, TriangleFeature::Edge(0));
        assert_eq!(f(Vec3::new(1.0, 1.0, 0.3)).1, TriangleFeature::Edge(1));
        assert_eq!(f(Vec3::new(-1.0, 0.5, 0.0)).1, TriangleFeature::Edge(2));
        let (q, _) = f(Vec3::new(1.0, 1.0, 0.0));
        assert!((q - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-15);
    }
}

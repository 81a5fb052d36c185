// The meshes' geometry, after mesh_layout.wgsl in the kernels that meet meshes (the
// sphere–mesh contacts, mesh.wgsl, and the candidate search, candidates.wgsl; each declares
// `mesh_geom`): vertices, face normals and the closest point of a triangle.

const FACE: u32 = 0u;
const EDGE: u32 = 1u;
const VERTEX: u32 = 2u;

fn vertex(s: u32, v: u32) -> Vec3 {
    let o = header(s, H_VERTICES) + 3u * v;
    return Vec3(mesh_geom[o], mesh_geom[o + 1u], mesh_geom[o + 2u]);
}

fn face_normal(s: u32, t: u32) -> Vec3 {
    let o = header(s, H_NORMALS) + 3u * t;
    return Vec3(mesh_geom[o], mesh_geom[o + 1u], mesh_geom[o + 2u]);
}

struct Closest {
    point: Vec3,
    feature: u32, // FACE, EDGE or VERTEX
    index: u32, // which edge (k → k+1) or vertex of the triangle
};

// Closest point of triangle (a, b, c) to p and its feature, by Voronoi regions (Ericson,
// Real-Time Collision Detection §5.1.5; icetank_core::contact::geometry::closest_point_triangle).
fn closest_point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Closest {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot3(ab, ap);
    let d2 = dot3(ac, ap);
    if d1 <= 0.0lf && d2 <= 0.0lf {
        return Closest(a, VERTEX, 0u);
    }
    let bp = p - b;
    let d3 = dot3(ab, bp);
    let d4 = dot3(ac, bp);
    if d3 >= 0.0lf && d4 <= d3 {
        return Closest(b, VERTEX, 1u);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0lf && d1 >= 0.0lf && d3 <= 0.0lf {
        let v = d1 / (d1 - d3);
        return Closest(a + ab * v, EDGE, 0u);
    }
    let cp = p - c;
    let d5 = dot3(ab, cp);
    let d6 = dot3(ac, cp);
    if d6 >= 0.0lf && d5 <= d6 {
        return Closest(c, VERTEX, 2u);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0lf && d2 >= 0.0lf && d6 <= 0.0lf {
        let w = d2 / (d2 - d6);
        return Closest(a + ac * w, EDGE, 2u);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0lf && (d4 - d3) >= 0.0lf && (d5 - d6) >= 0.0lf {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Closest(b + (c - b) * w, EDGE, 1u);
    }
    let denom = 1.0lf / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    return Closest(a + ab * v + ac * w, FACE, 0u);
}


//! Triangle meshes with the topology the contact rules need: welded vertices, unique edges,
//! the edges of each triangle, closedness and orientation.

use crate::math::{Real, Vec3};
use serde::{Deserialize, Serialize};

/// Something wrong with a mesh, with the triangle it concerns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MeshIssue {
    /// Zero-area triangle, dropped.
    Degenerate { triangle: usize },
    /// Same three vertices as an earlier triangle, dropped.
    Duplicate { triangle: usize, first: usize },
    /// Edge used by only one triangle: the mesh is open there.
    OpenEdge { triangle: usize, edges: usize },
    /// Edge used by more than two triangles.
    NonManifoldEdge { triangle: usize },
    /// Neighbouring triangles wind in opposite senses.
    InconsistentWinding { triangle: usize },
    /// A closed mesh whose normals pointed inwards; all were flipped.
    InvertedNormals,
}

impl std::fmt::Display for MeshIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeshIssue::Degenerate { triangle } => write!(f, "triangle {triangle} has zero area and was dropped"),
            MeshIssue::Duplicate { triangle, first } => {
                write!(f, "triangle {triangle} repeats triangle {first} and was dropped")
            }
            MeshIssue::OpenEdge { triangle, edges } => write!(
                f,
                "the mesh is open: {edges} edge(s) belong to one triangle only, first at triangle {triangle}; \
                 contacts use unsigned distances (two-sided surface)"
            ),
            MeshIssue::NonManifoldEdge { triangle } => {
                write!(f, "an edge of triangle {triangle} is shared by more than two triangles")
            }
            MeshIssue::InconsistentWinding { triangle } => write!(
                f,
                "triangle {triangle} winds opposite to a neighbour (inconsistent normals); \
                 contacts use unsigned distances"
            ),
            MeshIssue::InvertedNormals => write!(f, "normals pointed into the body and were flipped"),
        }
    }
}

/// A rigid triangle mesh in body coordinates (metres, relative to the structure's reference
/// point).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TriMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Unit face normals (outward for a closed mesh).
    pub normals: Vec<Vec3>,
    /// Unique edges as vertex pairs (smaller first).
    pub edges: Vec<[u32; 2]>,
    /// Edge k of a triangle joins its vertices k and (k+1) % 3.
    pub triangle_edges: Vec<[u32; 3]>,
    /// Triangles sharing each edge.
    pub edge_valence: Vec<u8>,
    /// Triangles sharing each vertex.
    pub vertex_valence: Vec<u16>,
    /// Closed, manifold and consistently wound: faces use signed distances.
    pub closed: bool,
}

impl TriMesh {
    /// Builds a mesh from triangle soup: welds vertices closer than `weld` (m), drops
    /// degenerate and duplicate triangles, finds edges, checks closedness and orientation.
    pub fn from_soup(points: &[[Vec3; 3]], weld: Real) -> (TriMesh, Vec<MeshIssue>) {
        let mut issues = Vec::new();
        // Weld by sorting quantised coordinates (deterministic, no hashing).
        let q = |v: Vec3| -> (i64, i64, i64) {
            let s = 1.0 / weld.max(1e-12);
            ((v.x * s).round() as i64, (v.y * s).round() as i64, (v.z * s).round() as i64)
        };
        let mut keyed: Vec<((i64, i64, i64), usize)> =
            points.iter().flatten().enumerate().map(|(k, v)| (q(*v), k)).collect();
        keyed.sort();
        let flat: Vec<Vec3> = points.iter().flatten().copied().collect();
        let mut index = vec![0u32; flat.len()];
        let mut vertices: Vec<Vec3> = Vec::new();
        let mut last: Option<(i64, i64, i64)> = None;
        for (key, k) in keyed {
            if last != Some(key) {
                vertices.push(flat[k]);
                last = Some(key);
            }
            index[k] = (vertices.len() - 1) as u32;
        }
        let mut triangles = Vec::new();
        let mut seen: Vec<([u32; 3], usize)> = Vec::new();
        for (t, _) in points.iter().enumerate() {
            let tri = [index[3 * t], index[3 * t + 1], index[3 * t + 2]];
            let (a, b, c) = (vertices[tri[0] as usize], vertices[tri[1] as usize], vertices[tri[2] as usize]);
            let area2 = (b - a).cross(c - a).length();
            let scale = (b - a).length().max((c - a).length()).max(1e-30);
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] || area2 <= 1e-12 * scale * scale {
                issues.push(MeshIssue::Degenerate { triangle: t });
                continue;
            }
            let mut sorted = tri;
            sorted.sort_unstable();
            seen.push((sorted, t));
            triangles.push((tri, t));
        }
        seen.sort();
        let mut dup = vec![false; points.len()];
        for w in seen.windows(2) {
            if w[0].0 == w[1].0 {
                issues.push(MeshIssue::Duplicate { triangle: w[1].1, first: w[0].1 });
                dup[w[1].1] = true;
            }
        }
        let triangles: Vec<[u32; 3]> = triangles.into_iter().filter(|(_, t)| !dup[*t]).map(|(tri, _)| tri).collect();
        let mut mesh = TriMesh { vertices, triangles, ..Default::default() };
        mesh.build_topology(&mut issues);
        (mesh, issues)
    }

    /// Builds a mesh from indexed triangles that are known to be clean (parametric shapes).
    pub fn from_indexed(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> (TriMesh, Vec<MeshIssue>) {
        let soup: Vec<[Vec3; 3]> = triangles
            .iter()
            .map(|t| [vertices[t[0] as usize], vertices[t[1] as usize], vertices[t[2] as usize]])
            .collect();
        let scale = vertices.iter().fold(0.0f64, |m, v| m.max(v.abs().max_element()));
        TriMesh::from_soup(&soup, 1e-9 * scale.max(1e-3))
    }

    fn build_topology(&mut self, issues: &mut Vec<MeshIssue>) {
        // Directed half-edges sorted by undirected key.
        let mut half: Vec<([u32; 2], usize, u8, bool)> = Vec::with_capacity(3 * self.triangles.len());
        for (t, tri) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (u, v) = (tri[k], tri[(k + 1) % 3]);
                half.push(([u.min(v), u.max(v)], t, k as u8, u < v));
            }
        }
        half.sort();
        self.edges.clear();
        self.edge_valence.clear();
        self.vertex_valence = vec![0; self.vertices.len()];
        for tri in &self.triangles {
            for &v in tri {
                self.vertex_valence[v as usize] = self.vertex_valence[v as usize].saturating_add(1);
            }
        }
        self.triangle_edges = vec![[0; 3]; self.triangles.len()];
        let mut open = 0usize;
        let mut first_open = None;
        let mut manifold = true;
        let mut consistent = true;
        let mut i = 0;
        while i < half.len() {
            let mut j = i;
            while j < half.len() && half[j].0 == half[i].0 {
                j += 1;
            }
            let e = self.edges.len() as u32;
            self.edges.push(half[i].0);
            self.edge_valence.push((j - i).min(255) as u8);
            for h in &half[i..j] {
                self.triangle_edges[h.1][h.2 as usize] = e;
            }
            match j - i {
                1 => {
                    open += 1;
                    first_open.get_or_insert(half[i].1);
                }
                2 => {
                    if half[i].3 == half[i + 1].3 {
                        if consistent {
                            issues.push(MeshIssue::InconsistentWinding { triangle: half[i + 1].1 });
                        }
                        consistent = false;
                    }
                }
                _ => {
                    if manifold {
                        issues.push(MeshIssue::NonManifoldEdge { triangle: half[i].1 });
                    }
                    manifold = false;
                }
            }
            i = j;
        }
        if let Some(t) = first_open {
            issues.push(MeshIssue::OpenEdge { triangle: t, edges: open });
        }
        self.closed = open == 0 && manifold && consistent && !self.triangles.is_empty();
        if self.closed && self.signed_volume() < 0.0 {
            for tri in self.triangles.iter_mut() {
                tri.swap(1, 2);
            }
            // Edge k of a flipped triangle (a, c, b): 0 = a–c (old 2), 1 = c–b (old 1), 2 = b–a (old 0).
            for te in self.triangle_edges.iter_mut() {
                *te = [te[2], te[1], te[0]];
            }
            issues.push(MeshIssue::InvertedNormals);
        }
        self.normals = self
            .triangles
            .iter()
            .map(|t| {
                let (a, b, c) = self.corners(t);
                (b - a).cross(c - a).normalize()
            })
            .collect();
    }

    #[inline]
    pub fn corners(&self, t: &[u32; 3]) -> (Vec3, Vec3, Vec3) {
        (self.vertices[t[0] as usize], self.vertices[t[1] as usize], self.vertices[t[2] as usize])
    }

    /// Enclosed volume (positive for outward normals), m³.
    pub fn signed_volume(&self) -> Real {
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Axis-aligned bounds (body frame).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.vertices
            .iter()
            .fold((Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY)), |(lo, hi), v| (lo.min(*v), hi.max(*v)))
    }

    /// Scales and then translates every vertex.
    pub fn transform(&mut self, scale: Real, offset: Vec3) {
        for v in self.vertices.iter_mut() {
            *v = *v * scale + offset;
        }
    }
}

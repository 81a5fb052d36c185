//! Structure meshes from files: STL (binary and ASCII, through stl_io) and OBJ (read here:
//! vertices and faces are all a rigid hull needs, and the reader names the offending line).

use crate::error::CaseError;
use icetank_core::Vec3;
use icetank_core::structures::mesh::{MeshIssue, TriMesh};
use std::path::Path;

/// A mesh read from a file, with the warnings its checks raised.
pub struct LoadedMesh {
    pub mesh: TriMesh,
    pub warnings: Vec<String>,
}

/// Reads an STL or OBJ file, scales it (file units → m) and offsets it (m).
pub fn load_mesh(path: &Path, scale: f64, offset: Vec3, key: &str) -> Result<LoadedMesh, CaseError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let bytes = std::fs::read(path).map_err(|e| {
        CaseError::new(path, key, format!("cannot read the mesh file: {e} (paths are relative to the case file)"))
    })?;
    parse_mesh(&bytes, &ext, scale, offset, path, key)
}

/// Reads a mesh from the bytes of an STL or OBJ file (`ext`: "stl" or "obj"); `path` and `key`
/// only name the source in errors and warnings.
pub fn parse_mesh(
    bytes: &[u8],
    ext: &str,
    scale: f64,
    offset: Vec3,
    path: &Path,
    key: &str,
) -> Result<LoadedMesh, CaseError> {
    let soup = match ext {
        "stl" => read_stl(bytes).map_err(|m| CaseError::new(path, key, m))?,
        "obj" => read_obj(bytes).map_err(|m| CaseError::new(path, key, m))?,
        other => {
            return Err(CaseError::new(
                path,
                key,
                format!("`.{other}` is not a mesh format icetank reads: use .stl or .obj"),
            ));
        }
    };
    if soup.is_empty() {
        return Err(CaseError::new(path, key, "the mesh has no triangles"));
    }
    let soup: Vec<[Vec3; 3]> = soup.iter().map(|t| t.map(|v| v * scale + offset)).collect();
    let (lo, hi) = soup
        .iter()
        .flatten()
        .fold((Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY)), |(a, b), v| (a.min(*v), b.max(*v)));
    let diag = (hi - lo).length();
    let (mesh, issues) = TriMesh::from_soup(&soup, 1e-7 * diag.max(1e-9));
    if mesh.triangles.is_empty() {
        return Err(CaseError::new(path, key, "every triangle of the mesh is degenerate or repeated"));
    }
    let warnings = issues
        .iter()
        .map(|i| match i {
            MeshIssue::InvertedNormals => format!("{}: {i}", path.display()),
            _ => format!("{}: {i}", path.display()),
        })
        .collect();
    Ok(LoadedMesh { mesh, warnings })
}

fn read_stl(bytes: &[u8]) -> Result<Vec<[Vec3; 3]>, String> {
    let mut cursor = std::io::Cursor::new(bytes);
    let mesh = stl_io::read_stl(&mut cursor).map_err(|e| format!("not a valid STL file ({e}); is it truncated?"))?;
    let v = |i: usize| -> Result<Vec3, String> {
        let p = mesh.vertices.get(i).ok_or_else(|| format!("vertex index {i} out of range"))?;
        let p = Vec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        if p.is_finite() { Ok(p) } else { Err(format!("vertex {i} is not a finite number")) }
    };
    mesh.faces.iter().map(|f| Ok([v(f.vertices[0])?, v(f.vertices[1])?, v(f.vertices[2])?])).collect()
}

fn read_obj(bytes: &[u8]) -> Result<Vec<[Vec3; 3]>, String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "an OBJ file is text (UTF-8); this one is not".to_string())?;
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut soup = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it
                    .take(3)
                    .map(|t| t.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("line {line_no}: a vertex is `v x y z` with three numbers"))?;
                if c.len() != 3 || c.iter().any(|x| !x.is_finite()) {
                    return Err(format!("line {line_no}: a vertex is `v x y z` with three finite numbers"));
                }
                vertices.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|t| {
                        let first = t.split('/').next().unwrap_or("");
                        let i: i64 =
                            first.parse().map_err(|_| format!("line {line_no}: `{t}` is not a vertex index"))?;
                        let k = if i < 0 { vertices.len() as i64 + i } else { i - 1 };
                        if k < 0 || k as usize >= vertices.len() {
                            return Err(format!(
                                "line {line_no}: vertex index {i} refers to no vertex defined before it"
                            ));
                        }
                        Ok(k as usize)
                    })
                    .collect::<Result<_, String>>()?;
                if idx.len() < 3 {
                    return Err(format!("line {line_no}: a face needs at least three vertices"));
                }
                for k in 1..idx.len() - 1 {
                    soup.push([vertices[idx[0]], vertices[idx[k]], vertices[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    Ok(soup)
}

/// Writes a mesh as binary STL (for examples and tests).
pub fn write_stl(path: &Path, mesh: &TriMesh) -> std::io::Result<()> {
    let tris: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .zip(&mesh.normals)
        .map(|(t, n)| {
            let (a, b, c) = mesh.corners(t);
            let f = |v: Vec3| stl_io::Vertex::new([v.x as f32, v.y as f32, v.z as f32]);
            stl_io::Triangle {
                normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                vertices: [f(a), f(b), f(c)],
            }
        })
        .collect();
    let mut f = std::fs::File::create(path)?;
    stl_io::write_stl(&mut f, tris.iter())
}

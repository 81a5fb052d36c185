// The structures' layout, after scalar.wgsl in every kernel that reads it (the step's, after
// common.wgsl, and the candidate search's, candidates.wgsl; each declares `mesh_topo`).
// mesh_topo starts with the structure count and a header of HEADER words per structure
// (offsets into mesh_topo, mesh_geom, mesh_dyn and mesh_motion); then the meshes, which never
// change; then, from the candidate part's start on, each structure's candidates (its active
// elements, their starts, their triangles), which every search writes afresh. mesh_dyn holds
// each structure's history per candidate, then its outputs per candidate.
const HEADER: u32 = 16u;
const H_VERTICES: u32 = 0u; // mesh_geom, 3 per vertex (the structure's own frame)
const H_NORMALS: u32 = 1u; // mesh_geom, 3 per triangle
const H_TRIANGLES: u32 = 2u; // mesh_topo, 3 vertex indices per triangle
const H_TRIANGLE_EDGES: u32 = 3u; // mesh_topo, 3 edge indices per triangle
const H_EDGE_VALENCE: u32 = 4u; // mesh_topo
const H_VERTEX_VALENCE: u32 = 5u; // mesh_topo
const H_ACTIVE: u32 = 6u; // mesh_topo: candidate elements, ascending
const H_ACTIVE_COUNT: u32 = 7u;
const H_START: u32 = 8u; // mesh_topo: candidate k's triangles are cand_tris[start[k]..start[k+1]]
const H_CAND_TRIS: u32 = 9u; // mesh_topo
const H_HISTORY: u32 = 10u; // mesh_dyn, 4 per candidate: spring, crushed depth
const H_OUTPUT: u32 = 11u; // mesh_dyn, OUTPUT per candidate
const H_CLOSED: u32 = 12u;
const H_MOTION: u32 = 13u; // mesh_motion: position, velocity (6) of step n at ring slot n % MOTION_RING
const H_LOAD: u32 = 14u; // mesh_motion: accumulated load (7), then the last step's (7)
const H_FRICTION: u32 = 15u; // mesh_geom: μ of the structure
// Per candidate: force (3), torque on the element (3), moment on the structure (3), normal
// force, in contact (0 or 1, at O_IN_CONTACT), panel (the deepest triangle), the elastic
// energy the contact holds (at O_STORED), what its dashpot, sliding and crushing took over the
// step, and the work the structure did on the element over the step (F · V_s Δt), J.
const OUTPUT: u32 = 17u;
const O_IN_CONTACT: u32 = 10u;
const O_STORED: u32 = 12u;

fn header(s: u32, field: u32) -> u32 {
    return mesh_topo[1u + HEADER * s + field];
}

fn structures() -> u32 {
    return mesh_topo[0];
}

const NONE: u32 = 0xffffffffu;

// Element i's slot in structure s's ascending candidate list (bisection), or NONE.
fn candidate_of(s: u32, i: u32) -> u32 {
    let list = header(s, H_ACTIVE);
    let n = header(s, H_ACTIVE_COUNT);
    var lo = 0u;
    var hi = n;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if mesh_topo[list + mid] < i {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    if lo < n && mesh_topo[list + lo] == i {
        return lo;
    }
    return NONE;
}

// The structures' triangle candidates found on the device (Structure::find_candidates, SPEC
// §2.5), after scalar.wgsl, mesh_layout.wgsl and geometry.wgsl: a triangle is a candidate of
// an element when the element lies in the triangle's box grown by r_max + margin and within
// r + margin of the triangle, margin twice the skin. Each element counts its triangles, in
// triangle order, for every structure due a search; for any other structure it keeps the
// triangles it had. Two prefix sums (scan.wgsl) over the counts, structure after structure,
// give each element its place; then each element writes its triangles, carries its spring and
// crushed depth over from the old list (slots do not change between reorders, so the slot
// is the label) and, where its structure searched, clears its output. So the lists are the
// CPU's, element for element, in its order; no atomics.

// The search's parameters, written by the host: the sizes, then per structure (at C_FIRST +
// C_PER s) its position at the search, whether it is due, the box of its mesh grown by the
// reach, and the offsets the new lists are written at (once the host knows their sizes).
const C_ELEMENTS: u32 = 0u;
const C_STRUCTURES: u32 = 1u;
const C_MARGIN: u32 = 2u;
const C_REACH: u32 = 3u; // r_max + margin
const C_FIRST: u32 = 4u;
const C_PER: u32 = 16u;
const S_POSITION: u32 = 0u; // 3
const S_DUE: u32 = 3u;
const S_LOW: u32 = 4u; // 3
const S_HIGH: u32 = 7u; // 3
const S_ACTIVE_COUNT: u32 = 10u;
const S_TRIANGLE_COUNT: u32 = 11u;
const S_ACTIVE: u32 = 12u; // new_topo: the candidate elements
const S_START: u32 = 13u; // new_topo: their starts, one more than the elements
const S_TRIANGLES: u32 = 14u; // new_topo: their triangles
const S_DYN: u32 = 15u; // new_dyn: the history (4 per candidate), then the outputs (OUTPUT)

@group(0) @binding(0) var<storage, read_write> cparams: array<Real>;
@group(0) @binding(1) var<storage, read_write> state: array<Real>;
@group(0) @binding(2) var<storage, read_write> props: array<Real>;
// The step's structures, with the old candidate lists.
@group(0) @binding(3) var<storage, read_write> mesh_topo: array<u32>;
@group(0) @binding(4) var<storage, read_write> mesh_geom: array<Real>;
@group(0) @binding(5) var<storage, read_write> mesh_dyn: array<Real>;
// Triangles per (structure, element), structure after structure, then (scan.wgsl) where each
// element's triangles start among its structure's and the ones before; [S n] is the total.
@group(0) @binding(6) var<storage, read_write> triangle_start: array<u32>;
// 1 per (structure, element) with a triangle, then (scan.wgsl) its place among the candidates.
@group(0) @binding(7) var<storage, read_write> active_start: array<u32>;
// The new candidate part of mesh_topo and the new mesh_dyn, copied into the step's after.
@group(0) @binding(8) var<storage, read_write> new_topo: array<u32>;
@group(0) @binding(9) var<storage, read_write> new_dyn: array<Real>;

fn elements() -> u32 {
    return u32(cparams[C_ELEMENTS]);
}

fn structure_param(s: u32, field: u32) -> Real {
    return cparams[C_FIRST + C_PER * s + field];
}

fn structure_word(s: u32, field: u32) -> u32 {
    return u32(structure_param(s, field));
}

fn structure_vec(s: u32, field: u32) -> Vec3 {
    let o = C_FIRST + C_PER * s + field;
    return Vec3(cparams[o], cparams[o + 1u], cparams[o + 2u]);
}

fn position(i: u32) -> Vec3 {
    return Vec3(state[9u * i], state[9u * i + 1u], state[9u * i + 2u]);
}

fn radius(i: u32) -> Real {
    return props[4u * i];
}

fn inside(p: Vec3, lo: Vec3, hi: Vec3) -> bool {
    return all(p >= lo) && all(p <= hi);
}

// Whether triangle t of structure s is a candidate of the element at p with radius r
// (Structure::find_candidates: the triangle in the world frame, its box, the closest point).
fn is_candidate(s: u32, t: u32, p: Vec3, r: Real) -> bool {
    let origin = structure_vec(s, S_POSITION);
    let tris = header(s, H_TRIANGLES);
    let a = vertex(s, mesh_topo[tris + 3u * t]) + origin;
    let b = vertex(s, mesh_topo[tris + 3u * t + 1u]) + origin;
    let c = vertex(s, mesh_topo[tris + 3u * t + 2u]) + origin;
    let reach = Vec3(cparams[C_REACH], cparams[C_REACH], cparams[C_REACH]);
    if !inside(p, min(min(a, b), c) - reach, max(max(a, b), c) + reach) {
        return false;
    }
    let d = closest_point_triangle(p, a, b, c).point - p;
    let within = r + cparams[C_MARGIN];
    return dot3(d, d) < within * within;
}

fn triangle_count(s: u32) -> u32 {
    return (header(s, H_TRIANGLE_EDGES) - header(s, H_TRIANGLES)) / 3u;
}

// Element i's triangles in structure s's old list: where they start and end.
fn old_triangles(s: u32, i: u32) -> vec2<u32> {
    let k = candidate_of(s, i);
    if k == NONE {
        return vec2<u32>(0u, 0u);
    }
    let start = header(s, H_START) + k;
    return vec2<u32>(mesh_topo[start], mesh_topo[start + 1u]);
}

// Whether element i may have candidates of structure s at all: it lies in the box of the
// whole mesh, grown by the reach, which holds every triangle's grown box.
fn near(s: u32, p: Vec3) -> bool {
    return inside(p, structure_vec(s, S_LOW), structure_vec(s, S_HIGH));
}

@compute @workgroup_size(64)
fn count_candidates(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    let n = elements();
    if i >= n {
        return;
    }
    let p = position(i);
    let r = radius(i);
    for (var s = 0u; s < structures(); s++) {
        var found = 0u;
        if structure_param(s, S_DUE) == 0.0lf {
            let old = old_triangles(s, i);
            found = old.y - old.x;
        } else if near(s, p) {
            for (var t = 0u; t < triangle_count(s); t++) {
                found += u32(is_candidate(s, t, p, r));
            }
        }
        triangle_start[s * n + i] = found;
        active_start[s * n + i] = u32(found > 0u);
    }
}

@compute @workgroup_size(64)
fn fill_candidates(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    let n = elements();
    if i >= n {
        return;
    }
    let p = position(i);
    let r = radius(i);
    for (var s = 0u; s < structures(); s++) {
        let at = s * n + i;
        let first = triangle_start[at];
        if triangle_start[at + 1u] == first {
            continue;
        }
        // Its place among structure s's candidates and where its triangles go.
        let k = active_start[at] - active_start[s * n];
        let local = first - triangle_start[s * n];
        let actives = structure_word(s, S_ACTIVE_COUNT);
        new_topo[structure_word(s, S_ACTIVE) + k] = i;
        new_topo[structure_word(s, S_START) + k] = local;
        if k + 1u == actives {
            new_topo[structure_word(s, S_START) + actives] = structure_word(s, S_TRIANGLE_COUNT);
        }
        let due = structure_param(s, S_DUE) != 0.0lf;
        let to = structure_word(s, S_TRIANGLES) + local;
        if due {
            var m = 0u;
            for (var t = 0u; t < triangle_count(s); t++) {
                if is_candidate(s, t, p, r) {
                    new_topo[to + m] = t;
                    m++;
                }
            }
        } else {
            let old = old_triangles(s, i);
            for (var m = old.x; m < old.y; m++) {
                new_topo[to + m - old.x] = mesh_topo[header(s, H_CAND_TRIS) + m];
            }
        }
        // A search carries the history over where it is not all zero (the host's carries only
        // those); an element new to the list starts with none. A structure that did not search
        // keeps its own.
        let h = structure_word(s, S_DYN) + 4u * k;
        let o = structure_word(s, S_DYN) + 4u * actives + OUTPUT * k;
        let old = candidate_of(s, i);
        var history = array<Real, 4>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
        if old != NONE {
            let was = header(s, H_HISTORY) + 4u * old;
            let kept = array<Real, 4>(mesh_dyn[was], mesh_dyn[was + 1u], mesh_dyn[was + 2u], mesh_dyn[was + 3u]);
            if !due || kept[0] != 0.0lf || kept[1] != 0.0lf || kept[2] != 0.0lf || kept[3] != 0.0lf {
                history = kept;
            }
        }
        for (var c = 0u; c < 4u; c++) {
            new_dyn[h + c] = history[c];
        }
        // A search clears the outputs (the next step writes them); a structure that did not
        // search keeps its own.
        for (var c = 0u; c < OUTPUT; c++) {
            var value = 0.0lf;
            if !due && old != NONE {
                value = mesh_dyn[header(s, H_OUTPUT) + OUTPUT * old + c];
            }
            new_dyn[o + c] = value;
        }
    }
}

// The Verlet list built on the device (Neighbours::rebuild, SPEC §2 "Neighbour search"), after
// scalar.wgsl: a cell grid over the elements' bounds, the elements binned into it, then every
// unbonded pair (i < j, neither crushed away) with centre distance below r_i + r_j + skin,
// each element's pairs sorted by j, so that the list is the CPU's, in its order, whatever
// order the binning's atomics left the cells in. The tangential history of a pair that was
// in the old list is carried over through the old list's incidence; the new list's incidence
// (each element's entries k << 1 | side, ascending in k: Incidence::build) is binned and
// sorted the same way. Integer atomics only; every float result is written by one invocation.

// The builder's parameters: the host writes the first five, grid_setup the rest.
const L_ELEMENTS: u32 = 0u;
const L_SKIN: u32 = 1u;
const L_CELL: u32 = 2u; // the smallest cell: 2 r_max + skin (Neighbours::rebuild)
const L_CAP: u32 = 3u; // most cells the grid may have
const L_CONTACTS: u32 = 4u; // pairs of the list whose incidence is built
const L_ORIGIN: u32 = 5u; // 3
const L_SIZE: u32 = 8u;
const L_DIMS: u32 = 9u; // 3

// CellGrid's bound on cells per axis.
const MAX_CELLS_PER_AXIS: u32 = 4096u;
const MAX_FINITE: Real = 1.7976931348623157e308lf;
const CRUSHED: u32 = 3u;

@group(0) @binding(0) var<storage, read_write> lparams: array<Real>;
@group(0) @binding(1) var<storage, read_write> state: array<Real>;
@group(0) @binding(2) var<storage, read_write> props: array<Real>;
@group(0) @binding(3) var<storage, read_write> kinds: array<u32>;
@group(0) @binding(4) var<storage, read_write> bond_pairs: array<u32>;
@group(0) @binding(5) var<storage, read_write> bond_intact: array<u32>;
@group(0) @binding(6) var<storage, read_write> bond_inc_start: array<u32>;
@group(0) @binding(7) var<storage, read_write> bond_inc: array<u32>;
// The step's contact list: the old one while the new is filled, the new one after.
@group(0) @binding(8) var<storage, read_write> contact_pairs: array<u32>;
@group(0) @binding(9) var<storage, read_write> contact_hist: array<Real>;
@group(0) @binding(10) var<storage, read_write> contact_inc_start: array<u32>;
@group(0) @binding(11) var<storage, read_write> contact_inc: array<u32>;
// Six per workgroup of elements: the low and the high corner of its finite positions.
@group(0) @binding(12) var<storage, read_write> bounds: array<Real>;
// Counts per cell, then (scan.wgsl) starts, then after the scatter each cell's end.
@group(0) @binding(13) var<storage, read_write> cells: array<atomic<u32>>;
@group(0) @binding(14) var<storage, read_write> members: array<u32>;
// Pairs per element, then (scan.wgsl) where each element's pairs start; [n] is the total.
@group(0) @binding(15) var<storage, read_write> pair_start: array<u32>;
// The new list while it is filled (the step's contact energy and output buffers, which the
// next step writes before it reads them): pairs, 2 per pair, and history, 4 per pair.
@group(0) @binding(16) var<storage, read_write> new_pairs: array<u32>;
@group(0) @binding(17) var<storage, read_write> new_hist: array<Real>;
// Entries per element, then starts, then after the scatter each element's end.
@group(0) @binding(18) var<storage, read_write> inc_fill: array<atomic<u32>>;

fn elements() -> u32 {
    return u32(lparams[L_ELEMENTS]);
}

fn position(i: u32) -> Vec3 {
    return Vec3(state[9u * i], state[9u * i + 1u], state[9u * i + 2u]);
}

fn radius(i: u32) -> Real {
    return props[4u * i];
}

fn gone(i: u32) -> bool {
    return kinds[i] == CRUSHED;
}

fn finite(p: Vec3) -> bool {
    return abs(p.x) <= MAX_FINITE && abs(p.y) <= MAX_FINITE && abs(p.z) <= MAX_FINITE;
}

var<workgroup> low: array<Vec3, WORKGROUP>;
var<workgroup> high: array<Vec3, WORKGROUP>;

// min and max are exact: the tree's order does not change the bounds.
fn reduce_bounds(lane: u32) {
    for (var half = WORKGROUP / 2u; half > 0u; half = half / 2u) {
        workgroupBarrier();
        if lane < half {
            low[lane] = min(low[lane], low[lane + half]);
            high[lane] = max(high[lane], high[lane + half]);
        }
    }
    workgroupBarrier();
}

// The bounds of each workgroup's elements (CellGrid::build skips positions that are not finite).
@compute @workgroup_size(64)
fn bounds_of_groups(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let i = item(gid, groups);
    var lo = Vec3(MAX_FINITE, MAX_FINITE, MAX_FINITE);
    var hi = -lo;
    if i < elements() {
        let p = position(i);
        if finite(p) {
            lo = p;
            hi = p;
        }
    }
    low[lane] = lo;
    high[lane] = hi;
    reduce_bounds(lane);
    if lane == 0u {
        let g = wid.x + wid.y * groups.x;
        for (var c = 0u; c < 3u; c++) {
            bounds[6u * g + c] = low[0][c];
            bounds[6u * g + 3u + c] = high[0][c];
        }
    }
}

fn axis(e: Real) -> u32 {
    return min(u32(min(e, f64(MAX_CELLS_PER_AXIS))) + 1u, MAX_CELLS_PER_AXIS);
}

// One workgroup: the bounds of all elements, then the grid as CellGrid::build sizes it (cells
// of at least 2 r_max + skin, doubled until there are at most L_CAP of them).
@compute @workgroup_size(64)
fn grid_setup(@builtin(local_invocation_index) lane: u32) {
    let groups = (elements() + WORKGROUP - 1u) / WORKGROUP;
    var lo = Vec3(MAX_FINITE, MAX_FINITE, MAX_FINITE);
    var hi = -lo;
    for (var g = lane; g < groups; g += WORKGROUP) {
        lo = min(lo, Vec3(bounds[6u * g], bounds[6u * g + 1u], bounds[6u * g + 2u]));
        hi = max(hi, Vec3(bounds[6u * g + 3u], bounds[6u * g + 4u], bounds[6u * g + 5u]));
    }
    low[lane] = lo;
    high[lane] = hi;
    reduce_bounds(lane);
    if lane != 0u {
        return;
    }
    lo = low[0];
    hi = high[0];
    if lo.x > hi.x {
        // No finite position at all.
        lo = ZERO3;
        hi = ZERO3;
    }
    var size = lparams[L_CELL];
    var dims = vec3<u32>(1u, 1u, 1u);
    loop {
        let ext = (hi - lo) / size;
        dims = vec3<u32>(axis(ext.x), axis(ext.y), axis(ext.z));
        if f64(dims.x) * f64(dims.y) * f64(dims.z) <= lparams[L_CAP] {
            break;
        }
        size = size * 2.0lf;
    }
    for (var c = 0u; c < 3u; c++) {
        lparams[L_ORIGIN + c] = lo[c];
        lparams[L_DIMS + c] = f64(dims[c]);
    }
    lparams[L_SIZE] = size;
}

fn dims() -> vec3<u32> {
    return vec3<u32>(u32(lparams[L_DIMS]), u32(lparams[L_DIMS + 1u]), u32(lparams[L_DIMS + 2u]));
}

// CellGrid::coords_of: a position outside the grid, or not finite, goes to a border cell.
fn coords_of(p: Vec3) -> vec3<u32> {
    let q = (p - Vec3(lparams[L_ORIGIN], lparams[L_ORIGIN + 1u], lparams[L_ORIGIN + 2u])) / lparams[L_SIZE];
    let n = dims();
    var c = vec3<u32>(0u, 0u, 0u);
    for (var k = 0u; k < 3u; k++) {
        if q[k] > 0.0lf && q[k] <= MAX_FINITE {
            c[k] = u32(min(q[k], f64(n[k] - 1u)));
        }
    }
    return c;
}

// CellGrid::cell_of, z fastest.
fn cell_index(c: vec3<u32>) -> u32 {
    let n = dims();
    return c.z + n.z * (c.y + n.y * c.x);
}

@compute @workgroup_size(64)
fn bin(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= elements() {
        return;
    }
    atomicAdd(&cells[cell_index(coords_of(position(i)))], 1u);
}

// After the scan: each element takes a place in its cell; once all have, cells[c] is where
// cell c ends, and cells[c − 1] where it starts.
@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= elements() {
        return;
    }
    members[atomicAdd(&cells[cell_index(coords_of(position(i)))], 1u)] = i;
}

fn cell_members(c: u32) -> vec2<u32> {
    var first = 0u;
    if c > 0u {
        first = atomicLoad(&cells[c - 1u]);
    }
    return vec2<u32>(first, atomicLoad(&cells[c]));
}

fn bonded(i: u32, j: u32) -> bool {
    for (var e = bond_inc_start[i]; e < bond_inc_start[i + 1u]; e++) {
        let entry = bond_inc[e];
        let k = entry >> 1u;
        var other = bond_pairs[2u * k];
        if (entry & 1u) == 0u {
            other = bond_pairs[2u * k + 1u];
        }
        if other == j && bond_intact[k] != 0u {
            return true;
        }
    }
    return false;
}

// The partners j > i of element i in the 27 cells around it (CellGrid::for_each_near); with
// `write`, they go to new_pairs from pair `first` on. Returns how many there are.
fn partners(i: u32, write: bool, first: u32) -> u32 {
    if gone(i) {
        return 0u;
    }
    let p = position(i);
    let h = Vec3(lparams[L_SIZE], lparams[L_SIZE], lparams[L_SIZE]);
    let a = coords_of(p - h);
    let b = coords_of(p + h);
    let skin = lparams[L_SKIN];
    var found = 0u;
    for (var z = a.z; z <= b.z; z++) {
        for (var y = a.y; y <= b.y; y++) {
            for (var x = a.x; x <= b.x; x++) {
                let range = cell_members(cell_index(vec3<u32>(x, y, z)));
                for (var m = range.x; m < range.y; m++) {
                    let j = members[m];
                    if j <= i || gone(j) {
                        continue;
                    }
                    let reach = radius(i) + radius(j) + skin;
                    let d = p - position(j);
                    if dot3(d, d) < reach * reach && !bonded(i, j) {
                        if write {
                            new_pairs[2u * (first + found)] = i;
                            new_pairs[2u * (first + found) + 1u] = j;
                        }
                        found++;
                    }
                }
            }
        }
    }
    return found;
}

@compute @workgroup_size(64)
fn count_pairs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= elements() {
        return;
    }
    pair_start[i] = partners(i, false, 0u);
}

// Each element's pairs, sorted by j, with the history its pair had in the old list: the
// stored tangential force is the force on the pair's first element, so it changes sign when
// the old list had the pair the other way round (Neighbours::rebuild keeps a history only
// where the spring or the crushed depth is non-zero).
@compute @workgroup_size(64)
fn fill_pairs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= elements() {
        return;
    }
    let first = pair_start[i];
    let count = partners(i, true, first);
    // Insertion sort: an element has a few dozen pairs at most.
    for (var m = first + 1u; m < first + count; m++) {
        let j = new_pairs[2u * m + 1u];
        var at = m;
        while at > first && new_pairs[2u * (at - 1u) + 1u] > j {
            new_pairs[2u * at + 1u] = new_pairs[2u * (at - 1u) + 1u];
            at--;
        }
        new_pairs[2u * at + 1u] = j;
    }
    for (var m = first; m < first + count; m++) {
        let j = new_pairs[2u * m + 1u];
        var hist = array<Real, 4>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
        for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
            let entry = contact_inc[e];
            let k = entry >> 1u;
            let mine = (entry & 1u) == 0u;
            var other = contact_pairs[2u * k];
            if mine {
                other = contact_pairs[2u * k + 1u];
            }
            if other != j {
                continue;
            }
            let spring = Vec3(contact_hist[4u * k], contact_hist[4u * k + 1u], contact_hist[4u * k + 2u]);
            let crushed = contact_hist[4u * k + 3u];
            if any(spring != ZERO3) || crushed != 0.0lf {
                var carried = spring;
                if !mine {
                    carried = -spring;
                }
                hist = array<Real, 4>(carried.x, carried.y, carried.z, crushed);
            }
            break;
        }
        for (var c = 0u; c < 4u; c++) {
            new_hist[4u * m + c] = hist[c];
        }
    }
}

// The incidence of the list in contact_pairs (L_CONTACTS pairs): counts, then (after the scan)
// the entries binned, then each element's entries sorted.
@compute @workgroup_size(64)
fn count_incidence(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if k >= u32(lparams[L_CONTACTS]) {
        return;
    }
    atomicAdd(&inc_fill[contact_pairs[2u * k]], 1u);
    atomicAdd(&inc_fill[contact_pairs[2u * k + 1u]], 1u);
}

@compute @workgroup_size(64)
fn scatter_incidence(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if k >= u32(lparams[L_CONTACTS]) {
        return;
    }
    contact_inc[atomicAdd(&inc_fill[contact_pairs[2u * k]], 1u)] = k << 1u;
    contact_inc[atomicAdd(&inc_fill[contact_pairs[2u * k + 1u]], 1u)] = (k << 1u) | 1u;
}

// Each element's entries in ascending order, and its start (the end of the element before).
@compute @workgroup_size(64)
fn sort_incidence(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= elements() {
        return;
    }
    var first = 0u;
    if i > 0u {
        first = atomicLoad(&inc_fill[i - 1u]);
    }
    let end = atomicLoad(&inc_fill[i]);
    for (var m = first + 1u; m < end; m++) {
        let entry = contact_inc[m];
        var at = m;
        while at > first && contact_inc[at - 1u] > entry {
            contact_inc[at] = contact_inc[at - 1u];
            at--;
        }
        contact_inc[at] = entry;
    }
    contact_inc_start[i + 1u] = end;
    if i == 0u {
        contact_inc_start[0] = 0u;
    }
}

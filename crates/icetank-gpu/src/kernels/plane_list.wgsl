// The plane list built on the device at each rebuild, after scalar.wgsl: which elements hold a
// tangential spring on the tank's planes (SPEC §2.6: walls and floor are planes, with the
// sphere–wall law of §2.5). An element holds a block of springs, one per plane in plane order,
// when its centre lies within r + skin of a plane at the rebuild: until the next rebuild it
// moves less than half the skin (the Verlet-list trigger of kick_drift), so no other element
// can touch a plane, and its spring stays zero as World::gather_forces leaves it. The springs'
// buffer (plane_springs in common.wgsl) holds a column of each element's block, −1 for none,
// then the blocks; so the column follows a locality reorder as any element's row, and the
// blocks need not move. A block is carried over from the element's old one, and is given out
// in element order by a prefix sum, so the layout is the same however the invocations run.

// The builder's parameters: elements, planes, skin (m), then point (3), normal (3) and
// friction (1) of each plane, as Params.planes in common.wgsl.
const P_ELEMENTS: u32 = 0u;
const P_PLANES: u32 = 1u;
const P_SKIN: u32 = 2u;
const P_FIRST: u32 = 4u;

@group(0) @binding(0) var<storage, read_write> pparams: array<Real>;
@group(0) @binding(1) var<storage, read_write> state: array<Real>;
@group(0) @binding(2) var<storage, read_write> props: array<Real>;
// The step's springs: the old column and blocks while the new ones are filled, then the new
// column (the host copies the new blocks in behind it).
@group(0) @binding(3) var<storage, read_write> plane_springs: array<Real>;
// 1 where an element holds a block, then (scan.wgsl) where each element's block lies; [n] is
// the number of blocks.
@group(0) @binding(4) var<storage, read_write> block_start: array<u32>;
@group(0) @binding(5) var<storage, read_write> new_blocks: array<Real>;

fn near_a_plane(i: u32) -> bool {
    let x = Vec3(state[9u * i], state[9u * i + 1u], state[9u * i + 2u]);
    let reach = props[4u * i] + pparams[P_SKIN];
    for (var p = 0u; p < u32(pparams[P_PLANES]); p++) {
        let at = P_FIRST + 7u * p;
        let point = Vec3(pparams[at], pparams[at + 1u], pparams[at + 2u]);
        let normal = Vec3(pparams[at + 3u], pparams[at + 4u], pparams[at + 5u]);
        if dot3(x - point, normal) < reach {
            return true;
        }
    }
    return false;
}

@compute @workgroup_size(64)
fn count_blocks(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i < u32(pparams[P_ELEMENTS]) {
        block_start[i] = select(0u, 1u, near_a_plane(i));
    }
}

// Each element writes its own new block and its own entry of the column, and reads only its
// own old block, so the column is rewritten in place.
@compute @workgroup_size(64)
fn fill_blocks(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    let n = u32(pparams[P_ELEMENTS]);
    if i >= n {
        return;
    }
    let width = 3u * u32(pparams[P_PLANES]);
    let old = plane_springs[i];
    let b = block_start[i];
    if block_start[i + 1u] == b {
        plane_springs[i] = -1.0lf;
        return;
    }
    for (var k = 0u; k < width; k++) {
        var spring = 0.0lf;
        if old >= 0.0lf {
            spring = plane_springs[n + width * u32(old) + k];
        }
        new_blocks[width * b + k] = spring;
    }
    plane_springs[i] = Real(b);
}

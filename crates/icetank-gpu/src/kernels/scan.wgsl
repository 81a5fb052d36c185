// An exclusive prefix sum of u32 counts, in place (after scalar.wgsl): the starts of the
// cells, of each element's pairs and of each element's contact entries (lists.wgsl). Integer
// sums are exact, so the result does not depend on the schedule. Three passes: each
// workgroup scans its block of SCAN_BLOCK counts and leaves the block's total; one workgroup
// scans the totals; each block adds its offset. The whole buffer is scanned: the counts past
// the live ones are zero, so every start past the last is the total.

const SCAN_THREADS: u32 = 256u;
const PER_THREAD: u32 = 4u;
const SCAN_BLOCK: u32 = 1024u;

@group(0) @binding(0) var<storage, read_write> data: array<u32>;
@group(0) @binding(1) var<storage, read_write> block_sums: array<u32>;

var<workgroup> partial: array<u32, SCAN_THREADS>;
var<workgroup> carry: u32;

fn block_of(wid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return wid.x + wid.y * groups.x;
}

// The inclusive scan of one value per thread across the workgroup (Hillis–Steele).
fn scan_workgroup(value: u32, lane: u32) -> u32 {
    partial[lane] = value;
    workgroupBarrier();
    for (var step = 1u; step < SCAN_THREADS; step = step * 2u) {
        var add = 0u;
        if lane >= step {
            add = partial[lane - step];
        }
        workgroupBarrier();
        partial[lane] = partial[lane] + add;
        workgroupBarrier();
    }
    return partial[lane];
}

@compute @workgroup_size(256)
fn scan_local(
    @builtin(local_invocation_index) lane: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let block = block_of(wid, groups);
    let len = arrayLength(&data);
    let first = block * SCAN_BLOCK + lane * PER_THREAD;
    var own = array<u32, PER_THREAD>();
    var sum = 0u;
    for (var k = 0u; k < PER_THREAD; k++) {
        if first + k < len {
            own[k] = data[first + k];
        }
        sum = sum + own[k];
    }
    let inclusive = scan_workgroup(sum, lane);
    var at = inclusive - sum;
    for (var k = 0u; k < PER_THREAD; k++) {
        if first + k < len {
            data[first + k] = at;
        }
        at = at + own[k];
    }
    if lane == SCAN_THREADS - 1u {
        block_sums[block] = inclusive;
    }
}

// One workgroup: the blocks' totals become their offsets.
@compute @workgroup_size(256)
fn scan_blocks(@builtin(local_invocation_index) lane: u32) {
    let blocks = (arrayLength(&data) + SCAN_BLOCK - 1u) / SCAN_BLOCK;
    if lane == 0u {
        carry = 0u;
    }
    workgroupBarrier();
    for (var round = 0u; round < blocks; round = round + SCAN_THREADS) {
        let b = round + lane;
        var value = 0u;
        if b < blocks {
            value = block_sums[b];
        }
        let before = carry;
        let inclusive = scan_workgroup(value, lane);
        if b < blocks {
            block_sums[b] = before + inclusive - value;
        }
        workgroupBarrier();
        if lane == SCAN_THREADS - 1u {
            carry = before + inclusive;
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(256)
fn scan_add(
    @builtin(local_invocation_index) lane: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let block = block_of(wid, groups);
    let len = arrayLength(&data);
    let offset = block_sums[block];
    for (var k = 0u; k < PER_THREAD; k++) {
        let at = block * SCAN_BLOCK + lane * PER_THREAD + k;
        if at < len {
            data[at] = data[at] + offset;
        }
    }
}

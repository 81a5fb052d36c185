// The locality reorder on the device (World::reorder in icetank-core; "Neighbours and
// parallelism" in physics.md): the host sorts the elements by cell from the device's
// positions, and the device's buffers follow its order here. A buffer of rows (an element's or a bond's words)
// takes its new order a column of words at a time through a scratch column, so that the
// scratch is one column long instead of the whole buffer; then the pairs of the bonds and of
// the contacts take their elements' new slots (Bonds::remap, Neighbours::remap).

// move_column: the rows, the words of a row, the first word of the column, the words of the
// column, and 0 to gather the column of the new order into the scratch, 1 to write it back
// into the rows. remap_pairs: the pairs, and 1 where each pair is to hold the smaller slot
// first (the bonds).
@group(0) @binding(0) var<storage, read_write> rparams: array<u32>;
// move_column: the old row of each new row. remap_pairs: the new slot of each old slot.
@group(0) @binding(1) var<storage, read_write> order: array<u32>;
@group(0) @binding(2) var<storage, read_write> data: array<u32>;
@group(0) @binding(3) var<storage, read_write> column: array<u32>;

@compute @workgroup_size(64)
fn move_column(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if k >= rparams[0] {
        return;
    }
    let width = rparams[1];
    let first = rparams[2];
    let words = rparams[3];
    for (var c = 0u; c < words; c++) {
        if rparams[4] == 0u {
            column[k * words + c] = data[order[k] * width + first + c];
        } else {
            data[k * width + first + c] = column[k * words + c];
        }
    }
}

@compute @workgroup_size(64)
fn remap_pairs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if k >= rparams[0] {
        return;
    }
    let x = order[data[2u * k]];
    let y = order[data[2u * k + 1u]];
    if rparams[1] == 1u {
        data[2u * k] = min(x, y);
        data[2u * k + 1u] = max(x, y);
    } else {
        data[2u * k] = x;
        data[2u * k + 1u] = y;
    }
}

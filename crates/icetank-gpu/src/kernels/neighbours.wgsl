// The lists' reference positions (the Verlet-list trigger itself is integrate.wgsl's
// kick_drift).

// After a rebuild without a reorder, the reference positions are the positions the lists were
// built from: copied here (World::rebuild_neighbours).
@compute @workgroup_size(64)
fn set_reference(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if i >= count(params.n_particles) {
        return;
    }
    for (var c = 0u; c < 3u; c++) {
        reference[3u * i + c] = state[9u * i + c];
    }
}

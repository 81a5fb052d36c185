// The Verlet-list trigger (World::update_neighbours): once any element has moved half the
// skin since the lists were built, the recording stops after the drift and the lists are
// rebuilt (lists.wgsl; on the host when it reorders). Where an element has moved 10 r_max, or
// its position is no longer finite, the host rebuilds them after checking the state, as
// World::rebuild_neighbours does.

@compute @workgroup_size(64)
fn watch(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if halted() || i >= count(params.n_particles) {
        return;
    }
    let d = position(i) - Vec3(reference[3u * i], reference[3u * i + 1u], reference[3u * i + 2u]);
    let moved = sqrt(dot3(d, d));
    if !(moved < params.suspect_distance) {
        atomicMax(&ctl.halt, HALT_SUSPECT);
    } else if !(moved <= params.half_skin) {
        atomicMax(&ctl.halt, HALT_REBUILD);
    }
}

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

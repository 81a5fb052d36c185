// Velocity Verlet (SPEC §2.7): the half kick and drift that open a step, and the half kick
// that closes it (World::kick_and_drift, World::kick). The step's clock ends it (energy.wgsl
// `end_of_step`, after the step's bookings).

// The opening half kick and drift, and the Verlet-list trigger (World::update_neighbours):
// once any element has moved half the skin since the lists were built, the recording stops
// after the drift and the lists are rebuilt (lists.wgsl; on the host when it reorders). Where
// an element has moved 10 r_max, or its position is no longer finite, the host rebuilds them
// after checking the state, as World::rebuild_neighbours does. The trigger goes to
// `ctl.moved`, which the kernels after this one read as a halt (`halted`) and end_of_step
// turns into one: this kernel reads only `ctl.halt`, so every element drifts, whichever of
// them moved first.
@compute @workgroup_size(64)
fn kick_drift(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if atomicLoad(&ctl.halt) != 0u || i >= count(params.n_particles) {
        return;
    }
    let half = 0.5lf * params.dt;
    let dt = params.dt;
    var x = position(i);
    var v = velocity(i);
    var w = spin(i);
    let kind = kinds[i];
    if kind == FREE {
        v = v + force(i) * (half / mass(i));
        w = w + torque(i) * (half / inertia(i));
        x = x + v * dt;
    } else if kind == PRESCRIBED {
        x = x + v * dt;
    } else {
        v = ZERO3;
        w = ZERO3;
    }
    state[9u * i] = x.x;
    state[9u * i + 1u] = x.y;
    state[9u * i + 2u] = x.z;
    store_motion(i, v, w);
    let d = x - Vec3(reference[3u * i], reference[3u * i + 1u], reference[3u * i + 2u]);
    let moved = sqrt(dot3(d, d));
    if !(moved < params.suspect_distance) {
        atomicMax(&ctl.moved, HALT_SUSPECT);
    } else if !(moved <= params.half_skin) {
        atomicMax(&ctl.moved, HALT_REBUILD);
    }
}

// The closing half kick of a world without structures (mesh.wgsl `kick_structures` in one
// with them).
@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if halted() || i >= count(params.n_particles) || kinds[i] != FREE {
        return;
    }
    close_step(i, force(i), torque(i));
}

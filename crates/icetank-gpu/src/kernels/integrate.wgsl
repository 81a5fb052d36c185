// Velocity Verlet (SPEC §2.7): the half kick and drift that open a step, the half kick that
// closes it, and the step's clock (World::kick_and_drift, World::kick).

@compute @workgroup_size(64)
fn kick_drift(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if halted() || i >= count(params.n_particles) {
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
}

// The closing half kick of a world without structures (mesh.wgsl `kick_structures` in one
// with them).
@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if halted() || i >= count(params.n_particles) || kinds[i] != FREE {
        return;
    }
    kick_element(i, force(i), torque(i));
}

// One invocation: the step is over. A bond that failed in it, or an element crushed away,
// stops the recording here, so that the host books it before the next step; `pending` keeps
// saying which (the host clears the control block before each batch).
@compute @workgroup_size(1)
fn end_of_step() {
    if halted() {
        return;
    }
    clock[0] = clock[0] + params.dt;
    ctl.step = ctl.step + 1u;
    if atomicLoad(&ctl.pending) != 0u {
        atomicStore(&ctl.halt, HALT_EVENT);
    }
}

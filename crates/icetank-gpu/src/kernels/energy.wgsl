// The energy budget (icetank_core::energy, SPEC §4 energy.csv).
//
// The ledger (EnergyLedger): each workgroup of the gather and the structures' pass has summed
// its elements' bookings of the step (common.wgsl `book`); end_of_step sums those partials and
// adds the step's sum to the run's, as World::step adds its step's ledger.
//
// The energy held (World::energy_state), at a load sample, not in the step: element i holds
// its kinetic energy and the potential of gravity and buoyancy when it is free; the elastic
// energy of its walls, and of the intact bonds and the contacts of which it is the first
// element; and, when free, that of its structure contacts. `held` books each element's share
// into its workgroup's partial, and held_total sums the partials into the ledger's HELD. The
// three sums travel in a Booking's first three fields (kinetic, elastic, potential).

var<workgroup> runs: array<Booking, WORKGROUP>;

// The partials summed in a fixed tree, each invocation a contiguous run of them, then the first
// invocation sums the runs in order; the sum is the first invocation's. Every invocation
// reaches the barrier, halted or not.
fn sum_partials(lane: u32, stop: bool) -> Booking {
    var sum = NO_BOOKING;
    if !stop {
        let n = booking_groups();
        let per = (n + WORKGROUP - 1u) / WORKGROUP;
        let end = min(n, (lane + 1u) * per);
        for (var g = lane * per; g < end; g++) {
            sum = add_booking(sum, load_booking(partial_at(g)));
        }
    }
    runs[lane] = sum;
    workgroupBarrier();
    var s = runs[0];
    if lane == 0u {
        for (var m = 1u; m < WORKGROUP; m++) {
            s = add_booking(s, runs[m]);
        }
    }
    return s;
}

// The step is over (one workgroup): its bookings go onto the ledger, its clock moves on, and a
// bond that failed in it, or an element crushed away, stops the recording here, so that the
// host books it before the next step; `pending` keeps saying which (the host clears the
// control block before each batch).
@compute @workgroup_size(64)
fn end_of_step(@builtin(local_invocation_id) lid: vec3<u32>) {
    let stop = halted();
    let s = sum_partials(lid.x, stop);
    if lid.x == 0u && !stop {
        store_booking(0u, add_booking(load_booking(0u), s));
        clock[0] = clock[0] + params.dt;
        ctl.step = ctl.step + 1u;
        if atomicLoad(&ctl.pending) != 0u {
            atomicStore(&ctl.halt, HALT_EVENT);
        }
    }
    // The step stopped after its drift: the next step's kick_drift stops too.
    let moved = atomicLoad(&ctl.moved);
    if lid.x == 0u && moved != 0u && atomicLoad(&ctl.halt) == 0u {
        atomicStore(&ctl.halt, moved);
    }
}

// icetank_core::water::buoyancy_potential: ρ_w g V ∫ f dz over the depth below the surface, of
// element i at x with radius r; zero clear of the water, or without water.
fn buoyancy_potential(i: u32, x: Vec3, r: Real) -> Real {
    let depth = r - (x.z - params.water_level);
    if params.has_water == 0.0lf || depth <= 0.0lf {
        return 0.0lf;
    }
    let s = min(depth, 2.0lf * r);
    let integral = (r * s * s * s - 0.25lf * s * s * s * s) / (4.0lf * r * r * r) + (depth - s);
    return params.water_weight * volume(i) * integral;
}

// The elastic energy bond k holds (icetank_core::bonds::bond_energy, with its length now).
fn bond_held(k: u32) -> Real {
    let ia = bond_pairs[2u * k];
    let ib = bond_pairs[2u * k + 1u];
    let ra = radius(ia);
    let rb = radius(ib);
    let rest = bond_axial[2u * k];
    let rbar = params.bond_radius_multiplier * min(ra, rb);
    let r2 = rbar * rbar;
    let area = PI * r2;
    let bend_inertia = 0.25lf * PI * r2 * r2;
    let kn = params.bond_modulus / rest;
    let v3 = 3u * k;
    let shear = Vec3(bond_shear[v3], bond_shear[v3 + 1u], bond_shear[v3 + 2u]);
    let bend = Vec3(bond_bend[v3], bond_bend[v3 + 1u], bond_bend[v3 + 2u]);
    let normal_force = kn * area * (length3(position(ib) - position(ia)) - rest);
    let ks = kn * params.bond_shear_over_normal;
    return bond_stored_energy(normal_force, shear, bond_axial[2u * k + 1u], bend, kn, ks, area, 2.0lf * bend_inertia, bend_inertia);
}

// The elastic energy sphere–sphere contact k holds (World::contact_energy): none when the
// spheres are apart or one of them was crushed away.
fn contact_held(k: u32) -> Real {
    let i = contact_pairs[2u * k];
    let j = contact_pairs[2u * k + 1u];
    if kinds[i] == CRUSHED || kinds[j] == CRUSHED {
        return 0.0lf;
    }
    let ri = radius(i);
    let rj = radius(j);
    let d = position(j) - position(i);
    let dist2 = dot3(d, d);
    let reach = ri + rj;
    if dist2 >= reach * reach || dist2 == 0.0lf {
        return 0.0lf;
    }
    let rmin = min(ri, rj);
    let kn = params.contact_modulus_pi * rmin * rmin / reach;
    let spring = Vec3(contact_hist[4u * k], contact_hist[4u * k + 1u], contact_hist[4u * k + 2u]);
    return stored_energy(kn, params.contact_poisson, reach - sqrt(dist2), contact_hist[4u * k + 3u], spring);
}

// Element i's share of the energy held, as (kinetic, elastic, potential) in a Booking.
fn held_by(i: u32) -> Booking {
    let x = position(i);
    let r = radius(i);
    let free = kinds[i] == FREE;
    var kinetic = 0.0lf;
    var potential = 0.0lf;
    if free {
        let v = velocity(i);
        let w = spin(i);
        kinetic = 0.5lf * mass(i) * dot3(v, v) + 0.5lf * inertia(i) * dot3(w, w);
        let g = Vec3(params.gravity_x, params.gravity_y, params.gravity_z);
        potential = -mass(i) * dot3(g, x);
        potential = potential + buoyancy_potential(i, x, r);
    }
    var elastic = 0.0lf;
    let np = count(params.n_planes);
    let block = plane_block(i, np);
    for (var p = 0u; p < np; p++) {
        let point = Vec3(params.planes[7u * p], params.planes[7u * p + 1u], params.planes[7u * p + 2u]);
        let normal = Vec3(params.planes[7u * p + 3u], params.planes[7u * p + 4u], params.planes[7u * p + 5u]);
        let dist = dot3(x - point, normal);
        if dist < r {
            // An element that holds no springs has a zero spring on every plane (gather.wgsl).
            var spring = ZERO3;
            if block != NO_BLOCK {
                let s = block + 3u * p;
                spring = Vec3(plane_springs[s], plane_springs[s + 1u], plane_springs[s + 2u]);
            }
            elastic = elastic + stored_energy(params.contact_modulus_pi * r, params.contact_poisson, r - dist, 0.0lf, spring);
        }
    }
    for (var e = bond_inc_start[i]; e < bond_inc_start[i + 1u]; e++) {
        let k = bond_inc[e] >> 1u;
        if (bond_inc[e] & 1u) == 0u && bond_intact[k] != 0u {
            elastic = elastic + bond_held(k);
        }
    }
    for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
        if (contact_inc[e] & 1u) == 0u {
            elastic = elastic + contact_held(contact_inc[e] >> 1u);
        }
    }
    if free {
        for (var s = 0u; s < structures(); s++) {
            let c = candidate_of(s, i);
            if c != NONE {
                let o = header(s, H_OUTPUT) + OUTPUT * c;
                if mesh_dyn[o + O_IN_CONTACT] != 0.0lf {
                    elastic = elastic + mesh_dyn[o + O_STORED];
                }
            }
        }
    }
    return Booking(kinetic, elastic, potential, 0.0lf, 0.0lf, 0.0lf, 0.0lf);
}

@compute @workgroup_size(64)
fn held(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let i = item(gid, groups);
    var share = NO_BOOKING;
    if i < count(params.n_particles) {
        share = held_by(i);
    }
    book(share, lid.x, wid, groups, false, false);
}

@compute @workgroup_size(64)
fn held_total(@builtin(local_invocation_id) lid: vec3<u32>) {
    let s = sum_partials(lid.x, false);
    if lid.x == 0u {
        store_booking(HELD, s);
    }
}

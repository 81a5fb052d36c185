// The per-element sum (World::gather_forces, then World::water_forces): gravity, the applied
// load and background damping, the element's bond and contact entries in incidence order, the
// tank's planes with their tangential springs (SPEC §2.5; an element out of reach of every
// plane holds none, plane_list.wgsl), then the water (SPEC §2.6:
// spherical-cap buoyancy, quadratic drag and drag torque). Each element writes only its own
// slots, so the sum is the same however the invocations are scheduled. Each element also books
// its share of the step's energy budget (energy.wgsl): the energy of the bonds and contacts of
// which it is the first element, and for a free element the work of its applied load and what
// its walls, background damping and water took; a prescribed element books the work it did
// on the ice through its bonds and contacts.

// The first element of a pair gets (F, M), the second (−F, −M + d × F), d from first to second;
// the first also sums the pair's energy (bonds: damped, released; contacts: damped, slid,
// crushing). (Bonds and contacts read different buffers; WGSL passes no storage pointers to
// functions, so the two gathers are written out twice.)
struct Sum {
    force: Vec3,
    torque: Vec3,
    energy: Vec3,
};

fn bond_entries(i: u32) -> Sum {
    var f = ZERO3;
    var t = ZERO3;
    var energy = ZERO3;
    for (var e = bond_inc_start[i]; e < bond_inc_start[i + 1u]; e++) {
        let entry = bond_inc[e];
        let k = entry >> 1u;
        let fk = Vec3(bond_force[3u * k], bond_force[3u * k + 1u], bond_force[3u * k + 2u]);
        let mk = Vec3(bond_torque[3u * k], bond_torque[3u * k + 1u], bond_torque[3u * k + 2u]);
        if (entry & 1u) == 0u {
            f = f + fk;
            t = t + mk;
            if bond_intact[k] != 0u {
                energy.x = energy.x + bond_energy[k];
            } else {
                energy.y = energy.y + bond_energy[k];
            }
        } else {
            let d = position(bond_pairs[2u * k + 1u]) - position(bond_pairs[2u * k]);
            f = f - fk;
            t = t + (cross3(d, fk) - mk);
        }
    }
    return Sum(f, t, energy);
}

fn contact_entries(i: u32) -> Sum {
    var f = ZERO3;
    var t = ZERO3;
    var energy = ZERO3;
    for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
        let entry = contact_inc[e];
        let k = entry >> 1u;
        let fk = Vec3(contact_out[6u * k], contact_out[6u * k + 1u], contact_out[6u * k + 2u]);
        let mk = Vec3(contact_out[6u * k + 3u], contact_out[6u * k + 4u], contact_out[6u * k + 5u]);
        if (entry & 1u) == 0u {
            f = f + fk;
            t = t + mk;
            energy = energy + Vec3(contact_energy[3u * k], contact_energy[3u * k + 1u], contact_energy[3u * k + 2u]);
        } else {
            let d = position(contact_pairs[2u * k + 1u]) - position(contact_pairs[2u * k]);
            f = f - fk;
            t = t + (cross3(d, fk) - mk);
        }
    }
    return Sum(f, t, energy);
}

// atan(x) for x in [0, 1]: three half-angle reductions tan(a/2) = t / (1 + √(1 + t²)) bring
// |t| below tan(π/32) ≈ 0.098, where the Taylor series to t²⁵ is exact to f64 rounding.
// (WGSL's trigonometric built-ins are 32-bit only on Vulkan.)
fn atan_unit(x: Real) -> Real {
    var t = x;
    for (var r = 0u; r < 3u; r++) {
        t = t / (1.0lf + sqrt(1.0lf + t * t));
    }
    let t2 = t * t;
    var sum = 0.0lf;
    for (var k = 12i; k >= 0i; k--) {
        let term = 1.0lf / f64(2i * k + 1i);
        sum = select(term, -term, (k & 1i) == 1i) + t2 * sum;
    }
    return 8.0lf * t * sum;
}

// acos(c) for c in [−1, 1] as 2 atan(√((1 − c)/(1 + c))).
fn acos64(c: Real) -> Real {
    if c <= -1.0lf {
        return PI;
    }
    let t = sqrt((1.0lf - c) / (1.0lf + c));
    if t <= 1.0lf {
        return 2.0lf * atan_unit(t);
    }
    return 2.0lf * (0.5lf * PI - atan_unit(1.0lf / t));
}

@compute @workgroup_size(64)
fn gather(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let i = item(gid, groups);
    let stop = halted();
    var share = NO_BOOKING;
    if !stop && i < count(params.n_particles) {
        share = gather_element(i);
    }
    book(share, lid.x, wid, groups, stop, false);
}

// Element i's sum, stored as its load; returns its booking.
fn gather_element(i: u32) -> Booking {
    let x = position(i);
    let v = velocity(i);
    let w = spin(i);
    let m = mass(i);
    let r = radius(i);
    let g = Vec3(params.gravity_x, params.gravity_y, params.gravity_z);
    var load_applied = ZERO3;
    if params.has_applied > 0.0lf {
        load_applied = Vec3(applied[3u * i], applied[3u * i + 1u], applied[3u * i + 2u]);
    }
    var f = m * g + load_applied - v * (params.background_damping * m);
    var t = ZERO3;
    let free = kinds[i] == FREE;
    let dt = params.dt;
    // The element's share of the step's energy budget, in the fields of EnergyLedger.
    var work = 0.0lf;
    var drag = 0.0lf;
    if free {
        work = dot3(load_applied, v) * dt;
        drag = params.background_damping * m * dot3(v, v) * dt;
    }
    let bonded = bond_entries(i);
    let touching = contact_entries(i);
    f = f + (bonded.force + touching.force);
    t = t + (bonded.torque + touching.torque);
    if kinds[i] == PRESCRIBED {
        work = work - dot3(bonded.force + touching.force, v) * dt;
    }
    var contact_damping = touching.energy.x;
    var friction = touching.energy.y;

    let np = count(params.n_planes);
    let block = plane_block(i, np);
    for (var p = 0u; p < np; p++) {
        let point = Vec3(params.planes[7u * p], params.planes[7u * p + 1u], params.planes[7u * p + 2u]);
        let normal = Vec3(params.planes[7u * p + 3u], params.planes[7u * p + 4u], params.planes[7u * p + 5u]);
        let s = block + 3u * p;
        let dist = dot3(x - point, normal);
        if dist >= r {
            if block != NO_BLOCK {
                plane_springs[s] = 0.0lf;
                plane_springs[s + 1u] = 0.0lf;
                plane_springs[s + 2u] = 0.0lf;
            }
            continue;
        }
        // The plane list holds every element that can reach a plane before the next rebuild.
        if block == NO_BLOCK {
            atomicStore(&ctl.halt, HALT_UNLISTED);
            continue;
        }
        let arm = -normal * dist;
        let kn = params.contact_modulus_pi * r;
        let res = contact_law(
            kn,
            params.contact_poisson,
            params.contact_damping_ratio,
            params.planes[7u * p + 6u],
            1.7976931348623157e308lf,
            r - dist,
            normal,
            v + cross3(w, arm),
            Vec3(plane_springs[s], plane_springs[s + 1u], plane_springs[s + 2u]),
            m,
            params.dt,
            0.0lf,
        );
        plane_springs[s] = res.spring.x;
        plane_springs[s + 1u] = res.spring.y;
        plane_springs[s + 2u] = res.spring.z;
        f = f + res.force;
        t = t + cross3(arm, res.force);
        if free {
            contact_damping = contact_damping + res.damped;
            friction = friction + res.slid;
        }
    }

    if params.has_water != 0.0lf {
        let sub = clamp(r - (x.z - params.water_level), 0.0lf, 2.0lf * r);
        if sub > 0.0lf {
            let fraction = sub * sub * (3.0lf * r - sub) / (4.0lf * r * r * r);
            let buoyancy = params.water_weight * volume(i) * fraction;
            var below = PI * r * r;
            if sub < r {
                below = PI * (2.0lf * r * sub - sub * sub);
            }
            let h = min(sub, 2.0lf * r);
            let c = clamp((r - h) / r, -1.0lf, 1.0lf);
            let side = r * r * acos64(c) - (r - h) * sqrt(max(2.0lf * r * h - h * h, 0.0lf));
            let u = v - Vec3(params.water_current_x, params.water_current_y, params.water_current_z);
            let uh = Vec3(u.x, u.y, 0.0lf);
            let drag_h = params.water_drag_h * side * length3(uh) * uh;
            let drag_v = params.water_drag_v * below * abs(u.z) * u.z;
            let r5 = r * ((r * r) * (r * r));
            let drag_torque = params.water_drag_r * r5 * length3(w) * fraction * w;
            let water_drag = Vec3(drag_h.x, drag_h.y, drag_v);
            f = f + (water_drag + Vec3(0.0lf, 0.0lf, buoyancy));
            t = t + drag_torque;
            if free {
                drag = drag - (dot3(water_drag, v) + dot3(drag_torque, w)) * dt;
            }
        }
    }
    store_load(i, f, t);
    // In the order of the EnergyLedger fields.
    return Booking(work, bonded.energy.x, contact_damping, friction, drag, bonded.energy.y, touching.energy.z);
}

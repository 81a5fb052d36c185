// Parallel bonds (Potyondy & Cundall 2004; SPEC §2.4, paper eqs. 1–3), one bond per
// invocation (icetank_core::bonds::BondLaw::update): total normal force, incremental shear,
// twist and bending rotated into the current frame, dashpots, the stresses of paper eq. 1
//   σ = F_n/A + |M_b| R̄/I,  τ = |F_s|/A + |M_t| R̄/J,
// and failure: in tension when σ > σ_b^n, in shear when τ > σ_b^s + μ_b max(0, −F_n/A), in
// crushing when −F_n/A passes the crushing strength. A failure is appended to `failures`
// (bond, time, mode, σ, τ, centre) and stops the recording at the end of the step. What the
// dashpots took over the step, or at failure the energy released (what the bond held less
// what the contact replacing it holds at once), goes to bond_energy: the first element books
// it as damping while the bond is intact, as fracture in the step it fails.

const TENSILE: Real = 1.0lf;
const SHEAR: Real = 2.0lf;
const CRUSHING: Real = 3.0lf;

@compute @workgroup_size(64)
fn bonds(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if halted() || k >= count(params.n_bonds) {
        return;
    }
    if bond_intact[k] == 0u {
        bond_energy[k] = 0.0lf;
        return;
    }
    let ia = bond_pairs[2u * k];
    let ib = bond_pairs[2u * k + 1u];
    let pa = position(ia);
    let pb = position(ib);
    let ra = radius(ia);
    let rb = radius(ib);
    let rest = bond_axial[2u * k];
    let dt = params.dt;
    let d = pb - pa;
    let dist = length3(d);
    let n = d * (1.0lf / dist);
    let rbar = params.bond_radius_multiplier * min(ra, rb);
    let r2 = rbar * rbar;
    let area = PI * r2;
    let bend_inertia = 0.25lf * PI * r2 * r2;
    let polar = 2.0lf * bend_inertia;
    let per_area = 1.0lf / area;
    let bend_factor = rbar / bend_inertia;
    let kn = params.bond_modulus / rest;
    let ks = kn * params.bond_shear_over_normal;
    let centre = pa + n * (ra + 0.5lf * (dist - ra - rb));
    let vrel = (velocity(ib) + cross3(spin(ib), centre - pb)) - (velocity(ia) + cross3(spin(ia), centre - pa));
    let vn = dot3(vrel, n);
    let vs = vrel - n * vn;
    let wrel = spin(ib) - spin(ia);
    let wt = dot3(wrel, n);
    let wbend = wrel - n * wt;

    let v3 = 3u * k;
    let shear_before = Vec3(bond_shear[v3], bond_shear[v3 + 1u], bond_shear[v3 + 2u]);
    let bend_before = Vec3(bond_bend[v3], bond_bend[v3 + 1u], bond_bend[v3 + 2u]);
    let normal_force = kn * area * (dist - rest);
    let shear_force = project_keep_length(shear_before, n) + vs * (ks * area * dt);
    let twist_moment = bond_axial[2u * k + 1u] + ks * polar * wt * dt;
    let bend_moment = project_keep_length(bend_before, n) + wbend * (kn * bend_inertia * dt);

    let sigma = normal_force * per_area + length3(bend_moment) * bend_factor;
    let tau = length3(shear_force) * per_area + abs(twist_moment) * (0.5lf * bend_factor);
    let compression = max(-normal_force * per_area, 0.0lf);
    let tau_strength = params.bond_shear_strength + params.bond_friction * compression;
    let tensile = sigma > params.bond_normal_strength;
    let sheared = tau > tau_strength;
    let crushed = compression > params.crushing_strength;
    if tensile || sheared || crushed {
        var mode = SHEAR;
        if crushed {
            mode = CRUSHING;
        } else if tensile && (!sheared || sigma / params.bond_normal_strength >= tau / tau_strength) {
            mode = TENSILE;
        }
        bond_intact[k] = 0u;
        zero_bond_output(k);
        let held = bond_stored_energy(normal_force, shear_force, twist_moment, bend_moment, kn, ks, area, polar, bend_inertia);
        let pressed = max(ra + rb - dist, 0.0lf);
        let rmin = min(ra, rb);
        let contact = 0.5lf * (params.bond_modulus * PI * rmin * rmin / (ra + rb)) * pressed * pressed;
        bond_energy[k] = held - contact;
        let slot = atomicAdd(&ctl.failures, 1u);
        if slot < count(params.failure_capacity) {
            let f = 8u * slot;
            failures[f] = f64(k);
            failures[f + 1u] = clock[0];
            failures[f + 2u] = mode;
            failures[f + 3u] = sigma;
            failures[f + 4u] = tau;
            failures[f + 5u] = centre.x;
            failures[f + 6u] = centre.y;
            failures[f + 7u] = centre.z;
        }
        atomicOr(&ctl.pending, PENDING_FAILURE);
        return;
    }

    var damp_n = 0.0lf;
    var damp_s = ZERO3;
    var damp_t = 0.0lf;
    var damp_b = ZERO3;
    if params.bond_damping_ratio > 0.0lf {
        let z2 = 2.0lf * params.bond_damping_ratio;
        let m = pair_inertia(ia, ib);
        let cn = z2 * sqrt(m.x * kn * area);
        let cb = z2 * sqrt(m.y * kn * bend_inertia);
        damp_n = cn * vn;
        damp_s = vs * (cn * params.bond_shear_ratio);
        damp_t = cb * params.bond_twist_ratio * wt;
        damp_b = wbend * cb;
    }
    bond_energy[k] = (damp_n * vn + dot3(damp_s, vs) + damp_t * wt + dot3(damp_b, wbend)) * dt;
    let shear_total = shear_force + damp_s;
    let force_on_a = n * (normal_force + damp_n) + shear_total;
    let torque_on_a = cross3(centre - pa, shear_total) + n * (twist_moment + damp_t) + bend_moment + damp_b;
    bond_shear[v3] = shear_force.x;
    bond_shear[v3 + 1u] = shear_force.y;
    bond_shear[v3 + 2u] = shear_force.z;
    bond_bend[v3] = bend_moment.x;
    bond_bend[v3 + 1u] = bend_moment.y;
    bond_bend[v3 + 2u] = bend_moment.z;
    bond_axial[2u * k + 1u] = twist_moment;
    bond_force[v3] = force_on_a.x;
    bond_force[v3 + 1u] = force_on_a.y;
    bond_force[v3 + 2u] = force_on_a.z;
    bond_torque[v3] = torque_on_a.x;
    bond_torque[v3 + 1u] = torque_on_a.y;
    bond_torque[v3 + 2u] = torque_on_a.z;
}

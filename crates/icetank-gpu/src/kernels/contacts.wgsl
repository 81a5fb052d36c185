// Unbonded sphere–sphere contacts, one pair per invocation (World::sphere_contacts): the
// overlap of two spheres, the contact law at the midpoint of the overlap, and the force and
// moment on the pair's first element (SPEC §2.3). The pair's history (tangential spring,
// crushed depth) stays in its slot of the host-built list; what its dashpot, sliding and
// crushing took over the step goes to contact_energy (the first element books it).

@compute @workgroup_size(64)
fn contacts(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = item(gid, groups);
    if halted() || k >= count(params.n_contacts) {
        return;
    }
    let i = contact_pairs[2u * k];
    let j = contact_pairs[2u * k + 1u];
    let pi = position(i);
    let pj = position(j);
    let ri = radius(i);
    let rj = radius(j);
    let gone = kinds[i] == CRUSHED || kinds[j] == CRUSHED;
    let d = pj - pi;
    let dist2 = dot3(d, d);
    let reach = ri + rj;
    if gone || dist2 >= reach * reach || dist2 == 0.0lf {
        for (var c = 0u; c < 4u; c++) {
            contact_hist[4u * k + c] = 0.0lf;
        }
        for (var c = 0u; c < 6u; c++) {
            contact_out[6u * k + c] = 0.0lf;
        }
        for (var c = 0u; c < 3u; c++) {
            contact_energy[3u * k + c] = 0.0lf;
        }
        return;
    }
    let dist = sqrt(dist2);
    let overlap = reach - dist;
    let n_ab = d / dist;
    let xc = pi + n_ab * (ri - 0.5lf * overlap);
    let vi = velocity(i) + cross3(spin(i), xc - pi);
    let vj = velocity(j) + cross3(spin(j), xc - pj);
    let rmin = min(ri, rj);
    let kn = params.contact_modulus_pi * rmin * rmin / (ri + rj);
    let spring = Vec3(contact_hist[4u * k], contact_hist[4u * k + 1u], contact_hist[4u * k + 2u]);
    let res = contact_law(
        kn,
        params.contact_poisson,
        params.contact_damping_ratio,
        params.contact_friction,
        crushing_force(rmin),
        overlap,
        -n_ab,
        vi - vj,
        spring,
        pair_inertia(i, j).x,
        params.dt,
        contact_hist[4u * k + 3u],
    );
    contact_hist[4u * k] = res.spring.x;
    contact_hist[4u * k + 1u] = res.spring.y;
    contact_hist[4u * k + 2u] = res.spring.z;
    contact_hist[4u * k + 3u] = res.crushed;
    let on_first = cross3(xc - pi, res.force);
    contact_out[6u * k] = res.force.x;
    contact_out[6u * k + 1u] = res.force.y;
    contact_out[6u * k + 2u] = res.force.z;
    contact_out[6u * k + 3u] = on_first.x;
    contact_out[6u * k + 4u] = on_first.y;
    contact_out[6u * k + 5u] = on_first.z;
    contact_energy[3u * k] = res.damped;
    contact_energy[3u * k + 1u] = res.slid;
    contact_energy[3u * k + 2u] = res.crushing;
}

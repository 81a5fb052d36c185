// Elements crushed away (World::crush_away; docs/physics.md): an element crushed to half its
// radius, summed over its contacts with elements (each its share r_i / (r_i + r_j) of the
// pair's crushed depth) and with structures, leaves the ice. After energy.wgsl, whose energies
// held it books.
//
// In every step the closing half kick (integrate.wgsl `kick`, mesh.wgsl `kick_structures`)
// says whether an element is due (`crushing_due` in common.wgsl): the step ends with an
// event. The host first adds the bonds that failed in that step to the contact list, as
// World::step pushes them before it crushes; then crush_flag lists the elements due, and
// crush_away, one invocation, takes them out in ascending order as World::crush_element does:
// it books the energy each held (kinetic, rotational, gravity's and buoyancy's potential, its
// contacts with elements and structures, its intact bonds, in that order) as crushing, breaks
// its intact bonds, stops it and marks it crushed.
//
// The log is the failures buffer (the host has taken the step's failures by then), of FIELDS
// floats a record: the elements due from its end (one float each), and from its start the
// records of what crush_away did, which the host books (World::book_bond_crushed,
// World::book_crushed_away): for each element in order, a record (bond, 0, CRUSHED_BOND, 0, 0,
// midpoint of its elements) for each bond it broke, then (element, energy held, ELEMENT_GONE,
// 0...). ctl.failures counts the elements due, then the records. A log too small for the
// records crush_away could write halts with HALT_LOG_FULL before anything changes, and the
// host grows it.

const FIELDS: u32 = 8u;
const CRUSHED_BOND: Real = 3.0lf; // BreakMode::Crushing, as bonds.wgsl writes a crushing failure
const ELEMENT_GONE: Real = 4.0lf;

fn log_floats() -> u32 {
    return FIELDS * count(params.failure_capacity);
}

@compute @workgroup_size(64)
fn crush_flag(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item(gid, groups);
    if crushing_due(i) {
        // The list's order is the atomic's; crush_away sorts it.
        let slot = atomicAdd(&ctl.failures, 1u);
        if slot < log_floats() {
            failures[log_floats() - 1u - slot] = f64(i);
        }
    }
}

fn write_record(r: u32, what: u32, a: Real, kind: Real, at: Vec3) {
    let f = FIELDS * r;
    failures[f] = f64(what);
    failures[f + 1u] = a;
    failures[f + 2u] = kind;
    failures[f + 3u] = 0.0lf;
    failures[f + 4u] = 0.0lf;
    failures[f + 5u] = at.x;
    failures[f + 6u] = at.y;
    failures[f + 7u] = at.z;
}

// What crush_element did: the energy the element held, J, and the log's next record.
struct Crushed {
    held: Real,
    next_record: u32,
};

// The energy element i holds as World::crush_element sums it, in its order, breaking its intact
// bonds and logging each from record first_record on.
fn crush_element(i: u32, first_record: u32) -> Crushed {
    var r = first_record;
    let v = velocity(i);
    let w = spin(i);
    let x = position(i);
    let g = Vec3(params.gravity_x, params.gravity_y, params.gravity_z);
    var held = 0.5lf * mass(i) * dot3(v, v) + 0.5lf * inertia(i) * dot3(w, w) - mass(i) * dot3(g, x);
    held = held + buoyancy_potential(i, x, radius(i));
    for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
        held = held + contact_held(contact_inc[e] >> 1u);
    }
    for (var s = 0u; s < structures(); s++) {
        let c = candidate_of(s, i);
        if c != NONE {
            let o = header(s, H_OUTPUT) + OUTPUT * c;
            if mesh_dyn[o + O_IN_CONTACT] != 0.0lf {
                held = held + mesh_dyn[o + O_STORED];
            }
        }
    }
    for (var e = bond_inc_start[i]; e < bond_inc_start[i + 1u]; e++) {
        let k = bond_inc[e] >> 1u;
        if bond_intact[k] == 0u {
            continue;
        }
        held = held + bond_held(k);
        bond_intact[k] = 0u;
        zero_bond_output(k);
        let midpoint = 0.5lf * (position(bond_pairs[2u * k]) + position(bond_pairs[2u * k + 1u]));
        write_record(r, k, 0.0lf, CRUSHED_BOND, midpoint);
        r = r + 1u;
    }
    return Crushed(held, r);
}

fn swap_floats(a: u32, b: u32) {
    let t = failures[a];
    failures[a] = failures[b];
    failures[b] = t;
}

// Restores the max-heap of the `size` floats from failures[base] below node `root`.
fn sift_down(base: u32, root: u32, size: u32) {
    var node = root;
    loop {
        let child = 2u * node + 1u;
        if child >= size {
            break;
        }
        var larger = node;
        if failures[base + larger] < failures[base + child] {
            larger = child;
        }
        if child + 1u < size && failures[base + larger] < failures[base + child + 1u] {
            larger = child + 1u;
        }
        if larger == node {
            break;
        }
        swap_floats(base + node, base + larger);
        node = larger;
    }
}

@compute @workgroup_size(1)
fn crush_away() {
    let len = log_floats();
    let due_count = atomicLoad(&ctl.failures);
    if due_count > len {
        atomicStore(&ctl.halt, HALT_LOG_FULL);
        return;
    }
    // The elements due, ascending (a heap sort, in place).
    let list = len - due_count;
    for (var k = due_count / 2u; k > 0u; k--) {
        sift_down(list, k - 1u, due_count);
    }
    for (var end = due_count; end > 1u; end--) {
        swap_floats(list, list + end - 1u);
        sift_down(list, 0u, end - 1u);
    }
    // At most one record for each element and each of its bonds, all before the list.
    var most = 0u;
    for (var a = list; a < len; a++) {
        let i = u32(failures[a]);
        most = most + 1u + bond_inc_start[i + 1u] - bond_inc_start[i];
    }
    if most > list / FIELDS {
        atomicStore(&ctl.halt, HALT_LOG_FULL);
        return;
    }
    var r = 0u;
    for (var a = list; a < len; a++) {
        let i = u32(failures[a]);
        let done = crush_element(i, r);
        r = done.next_record;
        var sums = load_booking(0u);
        sums.crushing = sums.crushing + done.held;
        store_booking(0u, sums);
        kinds[i] = CRUSHED;
        store_motion(i, ZERO3, ZERO3);
        write_record(r, i, done.held, ELEMENT_GONE, ZERO3);
        r = r + 1u;
    }
    atomicStore(&ctl.failures, r);
}

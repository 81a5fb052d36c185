// Sphere–mesh contacts (World::mesh_contacts, SPEC §2.5, paper eqs. 4–10): each candidate
// sphere of each structure meets its candidate triangles; every face, edge or vertex that
// touches it is a feature contact; a feature counts only where it is the local minimum of the
// distance (a face always, an edge or vertex when every triangle sharing it reports it), and
// the counted features give one contact: normal Σ δ_k n_k / |Σ δ_k n_k|, overlap |Σ δ_k n_k|,
// point Σ δ_k q_k / Σ δ_k (icetank_core::structures::contact_sphere_mesh). The contact law is
// the one of walls, k_n = π E_p R. One workgroup per structure sums the structure load in a
// fixed tree; then each element adds what its structures put on it, in structure order, and
// takes the step's closing half kick.
//
// Layout: mesh_layout.wgsl (HEADER and its fields, OUTPUT per candidate); the closest point:
// geometry.wgsl.

const MAX_FEATURES: u32 = 32u;

struct Feature {
    overlap: Real,
    normal: Vec3,
    point: Vec3,
    triangle: u32,
    rank: u32,
    id: u32,
};

struct MeshContact {
    found: bool,
    overlap: Real,
    normal: Vec3,
    point: Vec3,
    triangle: u32,
};

fn before(x: Feature, y: Feature) -> bool {
    if x.rank != y.rank {
        return x.rank < y.rank;
    }
    if x.id != y.id {
        return x.id < y.id;
    }
    return x.triangle < y.triangle;
}

fn contact_sphere_mesh(s: u32, first: u32, last: u32, p: Vec3, r: Real) -> MeshContact {
    var found: array<Feature, MAX_FEATURES>;
    var n = 0u;
    let closed = header(s, H_CLOSED) != 0u;
    let tris = header(s, H_TRIANGLES);
    for (var e = first; e < last; e++) {
        let t = mesh_topo[header(s, H_CAND_TRIS) + e];
        let v0 = mesh_topo[tris + 3u * t];
        let v1 = mesh_topo[tris + 3u * t + 1u];
        let v2 = mesh_topo[tris + 3u * t + 2u];
        let a = vertex(s, v0);
        let q = closest_point_triangle(p, a, vertex(s, v1), vertex(s, v2));
        var touches = false;
        var overlap = 0.0lf;
        var normal = ZERO3;
        if q.feature == FACE {
            let fnormal = face_normal(s, t);
            let d = dot3(p - a, fnormal);
            if closed {
                touches = d < r && d > -r;
                overlap = r - d;
                normal = fnormal;
            } else {
                touches = abs(d) < r;
                overlap = r - abs(d);
                normal = select(-fnormal, fnormal, d >= 0.0lf);
            }
        } else {
            // On a closed mesh an edge or vertex only touches a sphere in front of the face.
            let v = p - q.point;
            let dist = length3(v);
            let in_front = !closed || dot3(p - a, face_normal(s, t)) > 0.0lf;
            touches = in_front && dist < r && dist > 0.0lf;
            overlap = r - dist;
            normal = v / dist;
        }
        if touches && n < MAX_FEATURES {
            var id = t;
            if q.feature == EDGE {
                id = mesh_topo[header(s, H_TRIANGLE_EDGES) + 3u * t + q.index];
            } else if q.feature == VERTEX {
                id = mesh_topo[tris + 3u * t + q.index];
            }
            // Insertion in (rank, id, triangle) order.
            let f = Feature(overlap, normal, q.point, t, q.feature, id);
            var k = n;
            while k > 0u && before(f, found[k - 1u]) {
                found[k] = found[k - 1u];
                k--;
            }
            found[k] = f;
            n++;
        }
    }
    var none: MeshContact;
    none.found = false;
    if n == 0u {
        return none;
    }
    var sum = ZERO3;
    var point = ZERO3;
    var weight = 0.0lf;
    var counted = 0u;
    var deepest_overlap = 0.0lf;
    var panel = 0u;
    var k = 0u;
    while k < n {
        var j = k + 1u;
        while j < n && found[j].rank == found[k].rank && found[j].id == found[k].id {
            j++;
        }
        let c = found[k];
        let reports = j - k;
        var minimum = true;
        if c.rank == EDGE {
            minimum = reports == mesh_topo[header(s, H_EDGE_VALENCE) + c.id];
        } else if c.rank == VERTEX {
            minimum = reports == mesh_topo[header(s, H_VERTEX_VALENCE) + c.id];
        }
        if minimum {
            if c.overlap > deepest_overlap {
                deepest_overlap = c.overlap;
                panel = c.triangle;
            }
            sum = sum + c.normal * c.overlap;
            point = point + c.point * c.overlap;
            weight = weight + c.overlap;
            counted++;
        }
        k = j;
    }
    if counted == 0u {
        var deepest = found[0];
        for (var m = 1u; m < n; m++) {
            if found[m].overlap > deepest.overlap {
                deepest = found[m];
            }
        }
        return MeshContact(true, deepest.overlap, deepest.normal, deepest.point, deepest.triangle);
    }
    let overlap = length3(sum);
    if overlap <= 0.0lf || weight <= 0.0lf {
        return none;
    }
    return MeshContact(true, overlap, sum / overlap, point / weight, panel);
}

// Candidate g of all structures: its structure and its index there.
fn locate(g: u32) -> vec2<u32> {
    var first = 0u;
    for (var s = 0u; s < structures(); s++) {
        let count_s = header(s, H_ACTIVE_COUNT);
        if g < first + count_s {
            return vec2<u32>(s, g - first);
        }
        first += count_s;
    }
    return vec2<u32>(structures(), 0u);
}

fn clear_candidate(s: u32, k: u32) {
    for (var c = 0u; c < 4u; c++) {
        mesh_dyn[header(s, H_HISTORY) + 4u * k + c] = 0.0lf;
    }
    for (var c = 0u; c < OUTPUT; c++) {
        mesh_dyn[header(s, H_OUTPUT) + OUTPUT * k + c] = 0.0lf;
    }
}

@compute @workgroup_size(64)
fn mesh(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let g = item(gid, groups);
    if halted() {
        return;
    }
    let at = locate(g);
    let s = at.x;
    let k = at.y;
    if s >= structures() {
        return;
    }
    let i = mesh_topo[header(s, H_ACTIVE) + k];
    if kinds[i] == CRUSHED {
        clear_candidate(s, k);
        return;
    }
    let mo = header(s, H_MOTION) + 6u * ((ctl.first + ctl.step) % MOTION_RING);
    let origin = Vec3(mesh_motion[mo], mesh_motion[mo + 1u], mesh_motion[mo + 2u]);
    let structure_velocity = Vec3(mesh_motion[mo + 3u], mesh_motion[mo + 4u], mesh_motion[mo + 5u]);
    let start = header(s, H_START) + k;
    let r = radius(i);
    let local = position(i) - origin;
    let c = contact_sphere_mesh(s, mesh_topo[start], mesh_topo[start + 1u], local, r);
    if !c.found {
        // Apart, the pair forgets its crushed depth with its spring.
        clear_candidate(s, k);
        return;
    }
    let arm = c.point - local;
    let surface = velocity(i) + cross3(spin(i), arm);
    let h = header(s, H_HISTORY) + 4u * k;
    let res = contact_law(
        params.contact_modulus_pi * r,
        params.contact_poisson,
        params.contact_damping_ratio,
        mesh_geom[header(s, H_FRICTION)],
        crushing_force(r),
        c.overlap,
        c.normal,
        surface - structure_velocity,
        Vec3(mesh_dyn[h], mesh_dyn[h + 1u], mesh_dyn[h + 2u]),
        mass(i),
        params.dt,
        mesh_dyn[h + 3u],
    );
    mesh_dyn[h] = res.spring.x;
    mesh_dyn[h + 1u] = res.spring.y;
    mesh_dyn[h + 2u] = res.spring.z;
    mesh_dyn[h + 3u] = res.crushed;
    let on_element = cross3(arm, res.force);
    let moment = cross3(c.point, -res.force);
    let o = header(s, H_OUTPUT) + OUTPUT * k;
    let work = dot3(res.force, structure_velocity) * params.dt;
    let values = array<Real, 17>(
        res.force.x, res.force.y, res.force.z, on_element.x, on_element.y, on_element.z, moment.x, moment.y, moment.z,
        res.normal_force, 1.0lf, f64(c.triangle), res.stored, res.damped, res.slid, res.crushing, work,
    );
    for (var m = 0u; m < OUTPUT; m++) {
        mesh_dyn[o + m] = values[m];
    }
}

// The closing half kick of a world with structures (integrate.wgsl `kick` in one without):
// each element first adds what every structure puts on it, in structure order, and a free
// element books the structures' work and what the contacts took; then a free element is
// kicked with its whole load and says whether it is due to be crushed away. One pass, where
// the load was applied in one and the kick read it back in the next, with the same
// arithmetic.
@compute @workgroup_size(64)
fn kick_structures(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let i = item(gid, groups);
    let stop = halted();
    var share = NO_BOOKING;
    if !stop && i < count(params.n_particles) {
        let applied = apply_structures(i);
        share = applied.share;
        if kinds[i] == FREE {
            close_step(i, applied.force, applied.torque);
        }
    }
    book(share, lid.x, wid, groups, stop, true);
}

struct Applied {
    share: Booking,
    force: Vec3,
    torque: Vec3,
};

// What the structures put on element i, added to its load: its booking and its whole load.
fn apply_structures(i: u32) -> Applied {
    var share = NO_BOOKING;
    var f = force(i);
    var t = torque(i);
    var touched = false;
    let free = kinds[i] == FREE;
    for (var s = 0u; s < structures(); s++) {
        let k = candidate_of(s, i);
        if k != NONE {
            let o = header(s, H_OUTPUT) + OUTPUT * k;
            if mesh_dyn[o + O_IN_CONTACT] != 0.0lf {
                f = f + Vec3(mesh_dyn[o], mesh_dyn[o + 1u], mesh_dyn[o + 2u]);
                t = t + Vec3(mesh_dyn[o + 3u], mesh_dyn[o + 4u], mesh_dyn[o + 5u]);
                touched = true;
                if free {
                    share.work = share.work + mesh_dyn[o + 16u];
                    share.contact_damping = share.contact_damping + mesh_dyn[o + 13u];
                    share.friction = share.friction + mesh_dyn[o + 14u];
                    share.crushing = share.crushing + mesh_dyn[o + 15u];
                }
            }
        }
    }
    if touched {
        store_load(i, f, t);
    }
    return Applied(share, f, t);
}

// The structure load −Σ F, Σ M and the contact count over the candidates in contact: each
// of the workgroup's invocations sums a contiguous run of candidates, then a fixed tree
// pairs the partial sums; the step's load is kept and added to the batch's accumulator.
const LOAD_GROUP: u32 = 256u;
var<workgroup> partial: array<array<Real, 7>, LOAD_GROUP>;

@compute @workgroup_size(256)
fn mesh_load(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let s = wid.x;
    let lane = lid.x;
    // Every invocation reaches the barriers below, halted or not.
    let stop = halted();
    var sum = array<Real, 7>(0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf);
    if !stop && s < structures() {
        let n = header(s, H_ACTIVE_COUNT);
        let per = (n + LOAD_GROUP - 1u) / LOAD_GROUP;
        let end = min(n, (lane + 1u) * per);
        for (var k = lane * per; k < end; k++) {
            let o = header(s, H_OUTPUT) + OUTPUT * k;
            if mesh_dyn[o + O_IN_CONTACT] != 0.0lf {
                for (var c = 0u; c < 3u; c++) {
                    sum[c] = sum[c] - mesh_dyn[o + c];
                    sum[3u + c] = sum[3u + c] + mesh_dyn[o + 6u + c];
                }
                sum[6] = sum[6] + 1.0lf;
            }
        }
    }
    partial[lane] = sum;
    workgroupBarrier();
    for (var width = LOAD_GROUP / 2u; width > 0u; width = width / 2u) {
        if lane < width {
            for (var c = 0u; c < 7u; c++) {
                partial[lane][c] = partial[lane][c] + partial[lane + width][c];
            }
        }
        workgroupBarrier();
    }
    if lane == 0u && !stop && s < structures() {
        let l = header(s, H_LOAD);
        for (var c = 0u; c < 7u; c++) {
            mesh_motion[l + c] = mesh_motion[l + c] + partial[0][c];
            mesh_motion[l + 7u + c] = partial[0][c];
        }
    }
}

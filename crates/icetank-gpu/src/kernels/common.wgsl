// Prepended to every kernel of the step (after scalar.wgsl): its buffers, constants and the
// laws several passes share.
// ParticleKind, in the order of icetank_core::particles::ParticleKind.
const FREE: u32 = 0u;
const CLAMPED: u32 = 1u;
const PRESCRIBED: u32 = 2u;
const CRUSHED: u32 = 3u;

// Why the stepper stopped recording (Control.halt).
const HALT_REBUILD: u32 = 1u; // something moved half the skin: the lists are rebuilt
const HALT_EVENT: u32 = 2u; // a bond failed (its pair joins the contact list) or an element is crushed away
const HALT_SUSPECT: u32 = 3u; // a rebuild, after something moved suspect_distance: the host checks the state
const HALT_LOG_FULL: u32 = 4u; // crush.wgsl: the elements due to be crushed away and their log do not fit the log
const HALT_UNLISTED: u32 = 5u; // gather.wgsl: an element touched a plane it holds no springs for (a defect)

// Every constant of the step, written by the host once per batch. Counts are stored as Real so
// that the struct has one alignment; they are exact integers.
struct Params {
    dt: Real,
    gravity_x: Real,
    gravity_y: Real,
    gravity_z: Real,
    background_damping: Real,
    n_particles: Real,
    n_bonds: Real,
    n_contacts: Real,
    n_planes: Real,
    failure_capacity: Real,
    half_skin: Real,
    // The bond law (icetank_core::bonds::BondLaw).
    bond_modulus: Real,
    bond_normal_strength: Real,
    bond_shear_strength: Real,
    bond_friction: Real,
    bond_radius_multiplier: Real,
    bond_damping_ratio: Real,
    bond_shear_over_normal: Real,
    bond_shear_ratio: Real,
    bond_twist_ratio: Real,
    crushing_strength: Real,
    // 1 when the elements crush (crushing_strength is σ_cr), 0 when they do not.
    has_crushing: Real,
    // The contact material: E_p π, ν, ζ(e), μ.
    contact_modulus_pi: Real,
    contact_poisson: Real,
    contact_damping_ratio: Real,
    contact_friction: Real,
    // Water (icetank_core::water::Water), has_water = 0 or 1, and its products as the host
    // computes them: ρ_w g, −½ ρ_w C_dh, −½ ρ_w C_dv, −½ C_r ρ_w.
    has_water: Real,
    water_level: Real,
    water_current_x: Real,
    water_current_y: Real,
    water_current_z: Real,
    water_weight: Real,
    water_drag_h: Real,
    water_drag_v: Real,
    water_drag_r: Real,
    // 10 r_max: an element that has moved this far since the lists were built (or to a
    // non-finite position) makes the rebuild check the state first (World::rebuild_neighbours).
    suspect_distance: Real,
    // 1 when some element carries an applied load (the applied buffer holds them), 0 when
    // none does (the buffer is empty).
    has_applied: Real,
    // The tank's planes, constant like the rest: point (3), normal (3) and friction (1) of
    // each of n_planes. They share the parameters' buffer because a device may bind as few
    // as 32 storage buffers to a kernel (lavapipe does), and the step uses them all.
    planes: array<Real>,
};

// What the step that halts with HALT_EVENT holds for the host (bits of Control.pending).
const PENDING_FAILURE: u32 = 1u; // a bond failed
const PENDING_CRUSH: u32 = 2u; // an element is to be crushed away

struct Control {
    halt: atomic<u32>,
    pending: atomic<u32>,
    step: u32,
    failures: atomic<u32>,
    // The ring slot of mesh_motion that holds the batch's first step (its step number modulo
    // MOTION_RING, which the host sets in every kernel's source).
    first: u32,
    // HALT_REBUILD or HALT_SUSPECT from the Verlet-list trigger in kick_drift: a halt for the
    // kernels after it (integrate.wgsl).
    moved: atomic<u32>,
};

fn count(x: Real) -> u32 {
    return u32(x);
}

// icetank_core::math::project_keep_length: a stored tangential vector rotated into the plane
// normal to n, keeping its length (SPEC §2.3, §2.4).
fn project_keep_length(v: Vec3, n: Vec3) -> Vec3 {
    let len2 = dot3(v, v);
    if len2 == 0.0lf {
        return v;
    }
    let p = v - n * dot3(v, n);
    let plen2 = dot3(p, p);
    if plen2 == 0.0lf {
        return ZERO3;
    }
    return p * sqrt(len2 / plen2);
}

// icetank_core::contact::effective_mass with the infinite mass of a body that is not free
// expressed by which side is free.
fn effective_mass(ma: Real, mb: Real) -> Real {
    return ma * mb / (ma + mb);
}

// The step's buffers, one bind group shared by every pass (the host's layout in
// stepper.rs lists the same bindings). Per-element vectors are packed: state holds x, v, ω
// (9 per element), load holds F, M (6), props holds R, m, I, V (4).
@group(0) @binding(0) var<storage, read_write> params: Params;
@group(0) @binding(1) var<storage, read_write> ctl: Control;
@group(0) @binding(2) var<storage, read_write> clock: array<Real>;
@group(0) @binding(3) var<storage, read_write> state: array<Real>;
@group(0) @binding(4) var<storage, read_write> load: array<Real>;
@group(0) @binding(5) var<storage, read_write> applied: array<Real>;
@group(0) @binding(6) var<storage, read_write> props: array<Real>;
@group(0) @binding(7) var<storage, read_write> kinds: array<u32>;
@group(0) @binding(8) var<storage, read_write> reference: array<Real>;
@group(0) @binding(9) var<storage, read_write> bond_pairs: array<u32>;
// The bonds (SPEC §2.3), three floats a bond at most in each buffer, so that a device that
// binds as little as 128 MiB of a buffer (lavapipe; many integrated GPUs) holds a million
// elements: along the axis the rest length L_0 and the twisting moment M_t (2 per bond); the
// shear force F_s and the bending moment M_b (3 each); and for the gather, the bond's force and
// torque on A (3 each).
@group(0) @binding(10) var<storage, read_write> bond_axial: array<Real>;
@group(0) @binding(11) var<storage, read_write> bond_shear: array<Real>;
@group(0) @binding(12) var<storage, read_write> bond_bend: array<Real>;
@group(0) @binding(13) var<storage, read_write> bond_intact: array<u32>;
@group(0) @binding(14) var<storage, read_write> bond_force: array<Real>;
@group(0) @binding(15) var<storage, read_write> bond_torque: array<Real>;
@group(0) @binding(16) var<storage, read_write> failures: array<Real>;
@group(0) @binding(17) var<storage, read_write> bond_inc_start: array<u32>;
@group(0) @binding(18) var<storage, read_write> bond_inc: array<u32>;
@group(0) @binding(19) var<storage, read_write> contact_pairs: array<u32>;
@group(0) @binding(20) var<storage, read_write> contact_hist: array<Real>;
@group(0) @binding(21) var<storage, read_write> contact_out: array<Real>;
@group(0) @binding(22) var<storage, read_write> contact_inc_start: array<u32>;
@group(0) @binding(23) var<storage, read_write> contact_inc: array<u32>;
// The tank's planes' tangential springs: each element's block (−1 for none), then the blocks,
// 3 per plane in plane order (plane_list.wgsl).
@group(0) @binding(24) var<storage, read_write> plane_springs: array<Real>;
// Structures (mesh.wgsl lays them out).
@group(0) @binding(25) var<storage, read_write> mesh_topo: array<u32>;
@group(0) @binding(26) var<storage, read_write> mesh_geom: array<Real>;
@group(0) @binding(27) var<storage, read_write> mesh_dyn: array<Real>;
@group(0) @binding(28) var<storage, read_write> mesh_motion: array<Real>;
// The energy budget (energy.wgsl): what each contact and bond took over the step, and the
// ledger with its partial sums.
@group(0) @binding(29) var<storage, read_write> contact_energy: array<Real>;
@group(0) @binding(30) var<storage, read_write> bond_energy: array<Real>;
@group(0) @binding(31) var<storage, read_write> ledger: array<Real>;

// What one element books over a step, in the fields of icetank_core::energy::EnergyLedger, J.
struct Booking {
    work: Real,
    bond_damping: Real,
    contact_damping: Real,
    friction: Real,
    drag: Real,
    fracture: Real,
    crushing: Real,
};

const NO_BOOKING: Booking = Booking(0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf);
// The ledger: the run's sums (BOOKED, in the order of Booking), the energy the elements hold
// (HELD, energy.wgsl), then one partial sum per workgroup of the per-element passes
// (energy.wgsl adds them up).
const BOOKED: u32 = 7u;
const HELD: u32 = BOOKED;
var<workgroup> shares: array<Booking, WORKGROUP>;
var<workgroup> eighths: array<Booking, 8>;

fn add_booking(a: Booking, b: Booking) -> Booking {
    return Booking(
        a.work + b.work,
        a.bond_damping + b.bond_damping,
        a.contact_damping + b.contact_damping,
        a.friction + b.friction,
        a.drag + b.drag,
        a.fracture + b.fracture,
        a.crushing + b.crushing,
    );
}

// Where workgroup g's partial sum lies in the ledger.
fn partial_at(g: u32) -> u32 {
    return BOOKED * (2u + g);
}

// After the bookings' partials, the state summary of the guards (guards.wgsl): SUMMARY floats
// at summary_at(0), then workgroup g's partial at summary_at(1 + g).
const SUMMARY: u32 = 14u;

fn summary_at(k: u32) -> u32 {
    return partial_at(booking_groups()) + SUMMARY * k;
}

// The booking kept in the ledger at `at` (the run's sums at 0, partial g at partial_at(g)).
fn load_booking(at: u32) -> Booking {
    return Booking(
        ledger[at], ledger[at + 1u], ledger[at + 2u], ledger[at + 3u], ledger[at + 4u], ledger[at + 5u], ledger[at + 6u],
    );
}

fn store_booking(at: u32, b: Booking) {
    let values = array<Real, 7>(b.work, b.bond_damping, b.contact_damping, b.friction, b.drag, b.fracture, b.crushing);
    for (var c = 0u; c < BOOKED; c++) {
        ledger[at + c] = values[c];
    }
}

// Workgroups of the per-element passes, each with its partial in the ledger.
fn booking_groups() -> u32 {
    return (count(params.n_particles) + WORKGROUP - 1u) / WORKGROUP;
}

// The workgroup's bookings summed in a fixed order: eight invocations each sum a run of eight,
// then the first sums the eight (two barriers: a software driver pays for each one). The sum
// goes to the workgroup's partial (added to it when `add`, as the structures' pass adds to
// the gather's). Every invocation calls it, halted or not, so that all reach the barriers.
fn book(share: Booking, lane: u32, wid: vec3<u32>, groups: vec3<u32>, stop: bool, add: bool) {
    shares[lane] = share;
    workgroupBarrier();
    if lane < 8u {
        var s = shares[8u * lane];
        for (var m = 1u; m < 8u; m++) {
            s = add_booking(s, shares[8u * lane + m]);
        }
        eighths[lane] = s;
    }
    workgroupBarrier();
    let g = wid.x + wid.y * groups.x;
    if lane == 0u && !stop && g < booking_groups() {
        var s = eighths[0];
        for (var m = 1u; m < 8u; m++) {
            s = add_booking(s, eighths[m]);
        }
        let at = partial_at(g);
        if add {
            s = add_booking(load_booking(at), s);
        }
        store_booking(at, s);
    }
}

fn zero_bond_output(k: u32) {
    for (var c = 0u; c < 3u; c++) {
        bond_force[3u * k + c] = 0.0lf;
        bond_torque[3u * k + c] = 0.0lf;
    }
}

fn halted() -> bool {
    return atomicLoad(&ctl.halt) != 0u || atomicLoad(&ctl.moved) != 0u;
}

// Where element i's block of plane springs starts in plane_springs, for np planes; NO_BLOCK
// where it holds none, as an element out of reach of every plane does (plane_list.wgsl).
const NO_BLOCK: u32 = 0xffffffffu;

fn plane_block(i: u32, np: u32) -> u32 {
    let b = plane_springs[i];
    if b < 0.0lf {
        return NO_BLOCK;
    }
    return count(params.n_particles) + 3u * np * count(b);
}

fn position(i: u32) -> Vec3 {
    return Vec3(state[9u * i], state[9u * i + 1u], state[9u * i + 2u]);
}

fn velocity(i: u32) -> Vec3 {
    return Vec3(state[9u * i + 3u], state[9u * i + 4u], state[9u * i + 5u]);
}

fn spin(i: u32) -> Vec3 {
    return Vec3(state[9u * i + 6u], state[9u * i + 7u], state[9u * i + 8u]);
}

fn force(i: u32) -> Vec3 {
    return Vec3(load[6u * i], load[6u * i + 1u], load[6u * i + 2u]);
}

fn torque(i: u32) -> Vec3 {
    return Vec3(load[6u * i + 3u], load[6u * i + 4u], load[6u * i + 5u]);
}

fn store_load(i: u32, f: Vec3, t: Vec3) {
    load[6u * i] = f.x;
    load[6u * i + 1u] = f.y;
    load[6u * i + 2u] = f.z;
    load[6u * i + 3u] = t.x;
    load[6u * i + 4u] = t.y;
    load[6u * i + 5u] = t.z;
}

// The half kick of free element i under force f and torque t (World::kick).
fn kick_element(i: u32, f: Vec3, t: Vec3) {
    let half = 0.5lf * params.dt;
    store_motion(i, velocity(i) + f * (half / mass(i)), spin(i) + t * (half / inertia(i)));
}

fn store_motion(i: u32, v: Vec3, w: Vec3) {
    let s = 9u * i;
    state[s + 3u] = v.x;
    state[s + 4u] = v.y;
    state[s + 5u] = v.z;
    state[s + 6u] = w.x;
    state[s + 7u] = w.y;
    state[s + 8u] = w.z;
}

fn radius(i: u32) -> Real {
    return props[4u * i];
}

fn mass(i: u32) -> Real {
    return props[4u * i + 1u];
}

fn inertia(i: u32) -> Real {
    return props[4u * i + 2u];
}

fn volume(i: u32) -> Real {
    return props[4u * i + 3u];
}

// World::pair_inertia: the effective mass and moment of inertia of a pair as its dashpots see
// them; an element that is not free has infinite mass, and a pair of which neither is free
// uses both elements' own.
fn pair_inertia(i: u32, j: u32) -> vec2<f64> {
    let fi = kinds[i] == FREE;
    let fj = kinds[j] == FREE;
    if fi && !fj {
        return vec2<f64>(mass(i), inertia(i));
    }
    if fj && !fi {
        return vec2<f64>(mass(j), inertia(j));
    }
    return vec2<f64>(effective_mass(mass(i), mass(j)), effective_mass(inertia(i), inertia(j)));
}

// Largest elastic normal force of a contact of smaller radius r: σ_cr π r², or the largest
// float when the ice does not crush (ContactMaterial::crushing_force).
fn crushing_force(r: Real) -> Real {
    if params.has_crushing == 0.0lf {
        return 1.7976931348623157e308lf;
    }
    return params.crushing_strength * PI * r * r;
}

// The one contact law (icetank_core::contact::ContactLaw::force, SPEC §2.3, paper eq. 9):
// F_n = max(0, k_n (δ − δ_p) + c_n δ̇) capped at the crushing force F_y, and the incremental
// tangential spring rotated into the contact plane and capped at μ F_n; with what its dashpot,
// its sliding and its crushing took over the step (J) and the elastic energy it holds after it
// (ContactOutput::damped, slid, crushing and ContactLaw::stored_energy).
struct ContactResult {
    force: Vec3,
    normal_force: Real,
    spring: Vec3,
    crushed: Real,
    damped: Real,
    slid: Real,
    crushing: Real,
    stored: Real,
};

fn contact_law(
    kn: Real,
    poisson: Real,
    zeta: Real,
    friction: Real,
    crushing_force: Real,
    overlap: Real,
    normal: Vec3,
    relative_velocity: Vec3,
    spring_before: Vec3,
    effective: Real,
    dt: Real,
    crushed_before: Real,
) -> ContactResult {
    let ks = kn / (2.0lf * (1.0lf + poisson));
    let vn = dot3(relative_velocity, normal);
    let overlap_rate = -vn;
    let compression = overlap - crushed_before;
    var normal_force = 0.0lf;
    var elastic = 0.0lf;
    var crushed = crushed_before;
    var crushing = 0.0lf;
    if compression > 0.0lf {
        let trial = kn * compression;
        if trial > crushing_force {
            crushed = overlap - crushing_force / kn;
            normal_force = crushing_force;
            elastic = crushing_force;
            crushing = crushing_force * (crushed - crushed_before);
        } else {
            let damping = 2.0lf * zeta * sqrt(effective * kn);
            normal_force = clamp(trial + damping * overlap_rate, 0.0lf, crushing_force);
            elastic = trial;
        }
    }
    let vt = relative_velocity - normal * vn;
    let before = project_keep_length(spring_before, normal);
    let trial_spring = before - vt * (ks * dt);
    var spring = trial_spring;
    let cap = friction * normal_force;
    let len2 = dot3(spring, spring);
    var slid = 0.0lf;
    if len2 > cap * cap && len2 > 0.0lf {
        spring = spring * (cap / sqrt(len2));
        // The slip's work against the mean of the forces before and after, less the spring
        // energy gained.
        let work = -dot3(before + spring, before - trial_spring);
        let gained = dot3(spring, spring) - dot3(before, before);
        slid = (work - gained) / (2.0lf * ks);
    }
    let damped = (normal_force - elastic) * overlap_rate * dt;
    let stored = stored_energy(kn, poisson, overlap, crushed, spring);
    return ContactResult(normal * normal_force + spring, normal_force, spring, crushed, damped, slid, crushing, stored);
}

// The elastic energy a contact holds (ContactLaw::stored_energy): ½ k_n (δ − δ_p)² in its
// normal spring, ½ |F_t|² / k_s in its tangential one, J.
fn stored_energy(kn: Real, poisson: Real, overlap: Real, crushed: Real, spring: Vec3) -> Real {
    let ks = kn / (2.0lf * (1.0lf + poisson));
    let held = max(overlap - crushed, 0.0lf);
    return 0.5lf * kn * held * held + 0.5lf * dot3(spring, spring) / ks;
}

// The elastic energy a parallel bond holds in its normal force, shear force, twist and bending
// moment (icetank_core::bonds::bond_energy), J.
fn bond_stored_energy(
    normal_force: Real,
    shear_force: Vec3,
    twist_moment: Real,
    bend_moment: Vec3,
    kn: Real,
    ks: Real,
    area: Real,
    polar: Real,
    bend_inertia: Real,
) -> Real {
    return 0.5lf * normal_force * normal_force / (kn * area) + 0.5lf * dot3(shear_force, shear_force) / (ks * area)
        + 0.5lf * twist_moment * twist_moment / (ks * polar)
        + 0.5lf * dot3(bend_moment, bend_moment) / (kn * bend_inertia);
}

// Crushing (crush.wgsl, World::crush_away): an element crushed to half its radius, summed
// over its contacts with elements (each its share r_i / (r_i + r_j) of the pair's crushed
// depth) and with structures, is due to leave the ice. The closing half kick asks each free
// element after its kick, and sets PENDING_CRUSH: the step then ends with an event.
const CRUSHED_AWAY_DEPTH: Real = 0.5lf;

// Element i's crushed depth, summed over its contacts with elements and with structures.
fn crushed_depth(i: u32) -> Real {
    let ri = radius(i);
    var depth = 0.0lf;
    for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
        let k = contact_inc[e] >> 1u;
        let crushed = contact_hist[4u * k + 3u];
        if crushed > 0.0lf {
            let j = select(contact_pairs[2u * k], contact_pairs[2u * k + 1u], contact_pairs[2u * k] == i);
            depth = depth + crushed * ri / (ri + radius(j));
        }
    }
    for (var s = 0u; s < structures(); s++) {
        let k = candidate_of(s, i);
        if k != NONE {
            depth = depth + max(mesh_dyn[header(s, H_HISTORY) + 4u * k + 3u], 0.0lf);
        }
    }
    return depth;
}

fn crushing_due(i: u32) -> bool {
    return params.has_crushing != 0.0lf && i < count(params.n_particles) && kinds[i] == FREE
        && crushed_depth(i) >= CRUSHED_AWAY_DEPTH * radius(i);
}

// The closing half kick of free element i under its whole load, and whether it is due to be
// crushed away.
fn close_step(i: u32, f: Vec3, t: Vec3) {
    kick_element(i, f, t);
    if crushing_due(i) {
        atomicOr(&ctl.pending, PENDING_CRUSH);
    }
}

// The guards' view of the state (icetank_core::StateSummary; World::check and the energy-jump
// guard, SPEC §6: a blow-up stops the run with a clear message), and the recorders' extremes,
// summed on the device at every guard_every-th step of a lazy advance so that the motion need
// not come back: whether every position, velocity and spin is
// finite; the largest spring overlap of a sphere–sphere contact over the smaller radius (each
// element its contacts as first element); the box of the positions; the free elements'
// kinetic energy and mass; the fastest free element and the highest above the water (the
// first of equals). `summarise` reduces each workgroup's elements to its partial, eight by
// eight, and summary_total the partials in order: a fixed tree, whatever the scheduling. (The
// tree is common.wgsl's `book` for a Summary instead of a Booking: WGSL has no generics.)

struct Summary {
    finite: Real,
    overlap: Real,
    lower: Vec3,
    upper: Vec3,
    kinetic: Real,
    mass: Real,
    speed: Real,
    fastest: u32,
    height: Real,
    highest: u32,
};

const LARGEST: Real = 1.7976931348623157e308lf;
// No element: neutral for every merge.
const NO_SUMMARY: Summary = Summary(1.0lf, 0.0lf, Vec3(LARGEST, LARGEST, LARGEST), Vec3(-LARGEST, -LARGEST, -LARGEST), 0.0lf, 0.0lf, -1.0lf, NONE, -LARGEST, NONE);

var<workgroup> parts: array<Summary, WORKGROUP>;
var<workgroup> eighth_parts: array<Summary, 8>;

fn finite3(v: Vec3) -> bool {
    return abs(v.x) <= LARGEST && abs(v.y) <= LARGEST && abs(v.z) <= LARGEST;
}

// a's elements all come before b's: on equal speeds or heights the first element stays.
fn merge(a: Summary, b: Summary) -> Summary {
    var m = a;
    m.finite = min(a.finite, b.finite);
    m.overlap = max(a.overlap, b.overlap);
    m.lower = min(a.lower, b.lower);
    m.upper = max(a.upper, b.upper);
    m.kinetic = a.kinetic + b.kinetic;
    m.mass = a.mass + b.mass;
    if b.speed > a.speed {
        m.speed = b.speed;
        m.fastest = b.fastest;
    }
    if b.height > a.height {
        m.height = b.height;
        m.highest = b.highest;
    }
    return m;
}

fn summary_of(i: u32) -> Summary {
    let x = position(i);
    let v = velocity(i);
    var s = NO_SUMMARY;
    if !(finite3(x) && finite3(v) && finite3(spin(i))) {
        s.finite = 0.0lf;
    }
    s.lower = x;
    s.upper = x;
    let ri = radius(i);
    for (var e = contact_inc_start[i]; e < contact_inc_start[i + 1u]; e++) {
        if (contact_inc[e] & 1u) != 0u {
            continue;
        }
        let k = contact_inc[e] >> 1u;
        let j = contact_pairs[2u * k + 1u];
        if kinds[i] == CRUSHED || kinds[j] == CRUSHED {
            continue;
        }
        let rj = radius(j);
        let overlap = ri + rj - length3(x - position(j)) - contact_hist[4u * k + 3u];
        s.overlap = max(s.overlap, overlap / min(ri, rj));
    }
    if kinds[i] == FREE {
        let w = spin(i);
        s.kinetic = 0.5lf * mass(i) * dot3(v, v) + 0.5lf * inertia(i) * dot3(w, w);
        s.mass = mass(i);
        s.speed = length3(v);
        s.fastest = i;
        s.height = x.z - params.water_level * params.has_water;
        s.highest = i;
    }
    return s;
}

fn store_summary(at: u32, s: Summary) {
    let values = array<Real, 14>(
        s.finite, s.overlap, s.lower.x, s.lower.y, s.lower.z, s.upper.x, s.upper.y, s.upper.z,
        s.kinetic, s.mass, s.speed, f64(s.fastest), s.height, f64(s.highest),
    );
    for (var c = 0u; c < SUMMARY; c++) {
        ledger[at + c] = values[c];
    }
}

fn load_summary(at: u32) -> Summary {
    let l = at;
    return Summary(
        ledger[l], ledger[l + 1u], Vec3(ledger[l + 2u], ledger[l + 3u], ledger[l + 4u]),
        Vec3(ledger[l + 5u], ledger[l + 6u], ledger[l + 7u]), ledger[l + 8u], ledger[l + 9u], ledger[l + 10u],
        u32(ledger[l + 11u]), ledger[l + 12u], u32(ledger[l + 13u]),
    );
}

@compute @workgroup_size(64)
fn summarise(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let i = item(gid, groups);
    let lane = lid.x;
    var s = NO_SUMMARY;
    if i < count(params.n_particles) {
        s = summary_of(i);
    }
    parts[lane] = s;
    workgroupBarrier();
    if lane < 8u {
        var e = parts[8u * lane];
        for (var m = 1u; m < 8u; m++) {
            e = merge(e, parts[8u * lane + m]);
        }
        eighth_parts[lane] = e;
    }
    workgroupBarrier();
    let g = wid.x + wid.y * groups.x;
    if lane == 0u && g < booking_groups() {
        var e = eighth_parts[0];
        for (var m = 1u; m < 8u; m++) {
            e = merge(e, eighth_parts[m]);
        }
        store_summary(summary_at(1u + g), e);
    }
}

@compute @workgroup_size(64)
fn summary_total(@builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let n = booking_groups();
    let per = (n + WORKGROUP - 1u) / WORKGROUP;
    let end = min(n, (lane + 1u) * per);
    var s = NO_SUMMARY;
    for (var g = lane * per; g < end; g++) {
        s = merge(s, load_summary(summary_at(1u + g)));
    }
    parts[lane] = s;
    workgroupBarrier();
    if lane == 0u {
        var e = parts[0];
        for (var m = 1u; m < WORKGROUP; m++) {
            e = merge(e, parts[m]);
        }
        store_summary(summary_at(0u), e);
    }
}

//! The GPU stepper against the CPU reference on the same worlds.

use crate::harness;

use icetank_core::bonds::{BondParameters, BreakMode};
use icetank_core::lattice::{add_bonded_sites, hcp_cells};
use icetank_core::particles::{ParticleKind, ParticleSpec};
use icetank_core::stepper::{CpuStepper, LoadSums, Profiling, Stepper};
use icetank_core::water::Water;
use icetank_core::{ContactMaterial, Plane, Vec3, World, WorldParameters};

/// Bonds of the model ice's stiffness that never fail, with dashpot ratio `damping_ratio`.
fn unbreakable_bonds(damping_ratio: f64) -> BondParameters {
    BondParameters {
        modulus: 7.5e6,
        poisson: 0.3,
        normal_strength: 1e9,
        shear_strength: 1e9,
        friction: 0.3,
        radius_multiplier: 1.0,
        damping_ratio,
    }
}

/// A bonded sheet floating on water, clamped at one corner, pressed down at the far edge,
/// sliding on a floor plane and turning: every pass of the step is busy.
fn busy_sheet() -> World {
    let r = 0.005;
    let bonds = unbreakable_bonds(0.05);
    let material =
        ContactMaterial { modulus: 7.5e6, poisson: 0.3, friction: 0.3, restitution: 0.5, crushing_strength: None };
    let params = WorldParameters { dt: 1e-5, skin: 0.2 * r, ..Default::default() };
    let mut w = World::new(params, bonds, material);
    let sites = hcp_cells(12, 5, r, 3);
    add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, 3, 920.0, 0.0, Vec3::new(0.0, 0.0, -0.012), 0);
    w.water = Some(Water { current: Vec3::new(0.02, 0.0, 0.0), ..Water::default() });
    // A floor the lowest elements just touch.
    let bottom = w.particles.positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min) - r;
    w.planes.push(Plane { point: Vec3::new(0.0, 0.0, bottom + 2e-6), normal: Vec3::Z, friction: 0.4 });
    let x_max = w.particles.positions.iter().map(|p| p.x).fold(0.0, f64::max);
    for i in 0..w.particles.len() {
        let p = w.particles.positions[i];
        if p.x < 3.0 * r && p.y < 3.0 * r {
            w.particles.kinds[i] = ParticleKind::Clamped;
        } else if p.x > x_max - 2.0 * r {
            w.particles.external_forces[i] = Vec3::new(0.01, 0.0, -0.05);
        }
        let s = (i as f64 * 0.7).sin();
        w.particles.velocities[i] = Vec3::new(0.05, 0.02 * s, 0.01 * s);
        w.particles.angular_velocities[i] = Vec3::new(0.0, 0.5 * s, 0.2);
    }
    w
}

#[test]
fn two_thousand_steps_of_a_busy_sheet_agree_with_the_cpu_to_rounding() {
    let Some(mut gpu) = harness::gpu() else { return };
    let mut on_cpu = busy_sheet();
    let mut on_gpu = busy_sheet();
    harness::run(&mut CpuStepper, &mut on_cpu, 2000, 100);
    harness::run(&mut gpu, &mut on_gpu, 2000, 100);
    assert_eq!(on_cpu.steps, on_gpu.steps);
    assert_eq!(on_cpu.time, on_gpu.time);
    let p = (&on_cpu.particles, &on_gpu.particles);
    let moved = p.0.positions.iter().zip(&p.1.positions).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
    let start = busy_sheet().particles.positions;
    let travel = (0..p.0.len()).map(|i| p.0.positions[i].distance(start[p.0.labels[i] as usize])).fold(0.0, f64::max);
    eprintln!("after 2000 steps: largest travel {travel:.3e} m, largest CPU–GPU difference {moved:.3e} m");
    assert!(travel > 1e-4, "the sheet moves: {travel}");
    assert!(moved <= 1e-9, "positions differ by {moved:.3e} m");
    let force_scale = p.0.forces.iter().map(|f| f.length()).fold(0.0, f64::max);
    let force_diff = p.0.forces.iter().zip(&p.1.forces).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
    assert!(force_diff <= 1e-6 * force_scale, "forces differ by {force_diff:.3e} N of {force_scale:.3e} N");
    for k in 0..on_cpu.bonds.len() {
        let (a, b) = (on_cpu.bonds.states.get(k), on_gpu.bonds.states.get(k));
        assert!((a.shear_force - b.shear_force).length() <= 1e-6 * force_scale + 1e-12, "bond {k}");
    }
    let springs =
        on_cpu.plane_springs.iter().zip(&on_gpu.plane_springs).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
    assert!(springs <= 1e-6 * force_scale, "plane springs differ by {springs:.3e} N");
    assert!(on_cpu.plane_springs.iter().any(|s| s.length() > 0.0), "the floor carries friction");
    assert_eq!(on_cpu.neighbours.builds, on_gpu.neighbours.builds, "neighbour builds");
    // The bonded sheet has no contacts and builds its lists once; they are checked all the same.
    lists_agree(&on_cpu, &on_gpu, force_scale, false);
    ledgers_agree(&on_cpu, &on_gpu, &["work", "bond damping", "contact damping", "friction", "drag"]);
}

/// On the device only the elements within reach of a plane (their radius and the skin) hold
/// springs on it (plane_list.rs): of the busy sheet, its lowest layer, which rests on the
/// floor, and not the two above. The springs' buffer is a column of 8 bytes an element and a
/// block of 24 bytes a plane for each of those.
#[test]
fn only_the_elements_within_reach_of_a_plane_hold_springs_on_the_device() {
    let w = busy_sheet();
    let (n, np, p) = (w.particles.len(), w.planes.len(), &w.particles);
    let floor = w.planes[0];
    let reach = |i: usize| (p.positions[i] - floor.point).dot(floor.normal) < p.radii[i] + w.params.skin;
    let near = (0..n).filter(|&i| reach(i)).count();
    let lowest = p.positions.iter().map(|x| x.z).fold(f64::INFINITY, f64::min);
    let bottom_layer = p.positions.iter().filter(|x| x.z < lowest + 0.5 * p.radii[0]).count();
    assert_eq!(near, bottom_layer, "the lowest layer is within reach of the floor, and only it");
    assert!(3 * near <= n + 2 * n / 10, "{near} of {n} elements near the floor");
    let plan = icetank_gpu::GpuStepper::memory_plan(&w);
    let springs = plan.buffers.iter().find(|b| b.0 == "PlaneSprings").expect("the springs' buffer").1;
    let live = 8 * (n + 3 * np * near) as u64;
    assert!(springs >= live && springs < live + 16, "{springs} bytes planned for {live} live");
}

/// The contact lists are the same on both backends, pair for pair in the same order, with the
/// same incidence, the tangential history within rounding of `force_scale`, and the same
/// reference positions to rounding: the device's builds are the host's.
fn lists_agree(on_cpu: &World, on_gpu: &World, force_scale: f64, busy: bool) {
    let (a, b) = (&on_cpu.neighbours, &on_gpu.neighbours);
    assert_eq!(a.contacts.a, b.contacts.a, "first elements of the pairs");
    assert_eq!(a.contacts.b, b.contacts.b, "second elements of the pairs");
    assert_eq!(a.contacts.incidence.start, b.contacts.incidence.start);
    assert_eq!(a.contacts.incidence.entries, b.contacts.incidence.entries);
    let carried = a.contacts.springs.iter().filter(|s| s.length() > 0.0).count();
    assert!(!busy || carried > 0, "some pairs carry a tangential spring");
    for k in 0..a.contacts.len() {
        let (x, y) = (a.contacts.springs[k], b.contacts.springs[k]);
        assert!((x - y).length() <= 1e-6 * force_scale, "spring of pair {k}: {x} on the CPU, {y} on the GPU");
        assert!((a.contacts.crushed[k] - b.contacts.crushed[k]).abs() <= 1e-12, "crushed depth of pair {k}");
    }
    assert_eq!(a.reference.len(), b.reference.len());
    let off = a.reference.iter().zip(&b.reference).map(|(p, q)| p.distance(*q)).fold(0.0, f64::max);
    assert!(off <= 1e-9, "reference positions differ by {off:.3e} m");
    eprintln!("contact lists agree: {} pairs, {carried} with a tangential spring", a.contacts.len());
}

/// The structures' candidate lists are the same on both backends, element for element and
/// triangle for triangle in the same order, with the same contact history to rounding of
/// `force_scale`: the device's searches are the host's.
fn candidates_agree(on_cpu: &World, on_gpu: &World, force_scale: f64) {
    for (a, b) in on_cpu.structures.iter().zip(&on_gpu.structures) {
        let (x, y) = (&a.candidates, &b.candidates);
        assert!(!x.active.is_empty(), "the structure has candidates");
        assert_eq!(x.built_at, y.built_at, "the last search's position");
        assert_eq!(x.active, y.active, "candidate elements");
        assert_eq!(x.start, y.start, "their starts");
        assert_eq!(x.triangles, y.triangles, "their triangles");
        for k in 0..x.active.len() {
            let (p, q) = (x.springs[k], y.springs[k]);
            assert!((p - q).length() <= 1e-6 * force_scale, "spring of candidate {k}: {p} on the CPU, {q} on the GPU");
            assert!((x.crushed[k] - y.crushed[k]).abs() <= 1e-12, "crushed depth of candidate {k}");
        }
        assert_eq!(a.outputs.len(), b.outputs.len());
        for (p, q) in a.outputs.iter().zip(&b.outputs) {
            assert_eq!((p.in_contact, p.panel), (q.in_contact, q.panel), "a candidate's contact");
            assert!((p.force - q.force).length() <= 1e-6 * force_scale, "a candidate's force");
        }
        eprintln!("candidate lists agree: {} elements, {} triangles", x.active.len(), x.triangles.len());
    }
}

/// The energy budget of a GPU run is the CPU's to rounding: every column of the ledger, the
/// stored energies, and the residual. `busy` names the columns the run must have booked.
fn ledgers_agree(on_cpu: &World, on_gpu: &World, busy: &[&str]) {
    let columns = |w: &World| {
        let e = w.energy;
        [
            ("work", e.work),
            ("bond damping", e.bond_damping),
            ("contact damping", e.contact_damping),
            ("friction", e.friction),
            ("drag", e.drag),
            ("fracture", e.fracture),
            ("crushing", e.crushing),
        ]
    };
    let (a, b) = (columns(on_cpu), columns(on_gpu));
    let scale = a.iter().map(|c| c.1.abs()).fold(0.0, f64::max);
    eprintln!("energy ledger, CPU against GPU (J): {a:?} / {b:?}");
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * scale, "{name}: {x:e} J on the CPU, {y:e} J on the GPU");
        if busy.contains(name) {
            assert!(*x > 0.0, "the run books {name}: {x:e} J");
        }
    }
    let (sa, sb) = (on_cpu.energy_state(), on_gpu.energy_state());
    for (name, x, y) in [("kinetic", sa.kinetic, sb.kinetic), ("elastic", sa.elastic, sb.elastic)] {
        assert!((x - y).abs() <= 1e-9 * x.abs().max(scale), "{name}: {x:e} J on the CPU, {y:e} J on the GPU");
    }
}

#[test]
fn a_gpu_run_repeats_bit_for_bit() {
    let Some(mut gpu) = harness::gpu() else { return };
    let (mut a, mut b) = (busy_sheet(), busy_sheet());
    harness::run(&mut gpu, &mut a, 600, 600);
    harness::run(&mut gpu, &mut b, 600, 37);
    for i in 0..a.particles.len() {
        assert_eq!(a.particles.positions[i], b.particles.positions[i], "element {i}");
        assert_eq!(a.particles.angular_velocities[i], b.particles.angular_velocities[i]);
    }
}

#[test]
fn every_stepper_names_its_backend() {
    let names: Vec<&str> = harness::steppers().iter().map(|s| s.backend()).collect();
    assert_eq!(names[0], "cpu");
    assert!(names.len() == 1 || names[1] == "gpu");
}

/// A two-layer sheet on water, clamped on three sides, broken by a cylinder towed at 0.5 m/s.
fn towed_cylinder() -> World {
    use icetank_core::structures::{Motion, Structure, shapes};
    let r = 0.008;
    let bonds = BondParameters {
        modulus: 7.5e6,
        poisson: 0.3,
        normal_strength: 40e3,
        shear_strength: 40e3,
        friction: 0.2,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    };
    let material =
        ContactMaterial { modulus: 7.5e6, poisson: 0.3, friction: 0.2, restitution: 0.3, crushing_strength: None };
    let mut w = World::new(WorldParameters { dt: 2e-5, ..Default::default() }, bonds, material);
    w.water = Some(Water::default());
    let sites = hcp_cells(25, 8, r, 2);
    add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, 2, 920.0, 0.0, Vec3::new(0.0, 0.0, -0.02), 0);
    let (x_max, y_max) = w.particles.positions.iter().fold((0.0f64, 0.0f64), |(a, b), p| (a.max(p.x), b.max(p.y)));
    for i in 0..w.particles.len() {
        let p = w.particles.positions[i];
        if p.x > x_max - 3.0 * r || p.y < 3.0 * r || p.y > y_max - 3.0 * r {
            w.particles.kinds[i] = ParticleKind::Clamped;
        }
    }
    let mesh = shapes::cylinder(0.08, -0.1, 0.1, 48);
    let motion = Motion::Tow { velocity: Vec3::new(0.5, 0.0, 0.0), start: 0.0, ramp: 0.01 };
    w.structures.push(Structure::new("cylinder", mesh, Vec3::new(-0.0405, 0.5 * y_max, 0.0), motion, 0.15));
    w
}

#[test]
fn a_towed_cylinder_breaking_the_sheet_loads_alike_on_both_backends() {
    compare_towed_cylinder(None);
}

#[test]
fn a_towed_cylinder_crushing_the_ice_crushes_the_same_elements_on_both_backends() {
    let (crushed, _) = compare_towed_cylinder(Some(30e3));
    assert!(crushed > 0, "elements are crushed away");
}

/// Ice ten times stronger in crushing: bonds fail in tension and shear around the elements the
/// cylinder crushes away, and the steps where they fail move only their pairs.
#[test]
fn a_towed_cylinder_breaking_and_crushing_the_ice_breaks_and_crushes_alike_on_both_backends() {
    let (crushed, failing) = compare_towed_cylinder(Some(300e3));
    assert!(crushed > 0 && failing > 0, "elements are crushed away ({crushed}) and bonds fail ({failing} steps)");
}

/// Profiling times each kernel in a pass of its own and clocks the host's work; the run is
/// the same bits, and the times add up: no part is longer than the run, the kernels ran at
/// every step, and the events of a breaking tow are booked where they happened.
#[test]
fn profiling_a_gpu_run_changes_no_bit_and_accounts_for_its_time() {
    let Some(mut plain) = harness::gpu() else { return };
    let Some(mut profiled) = harness::gpu() else { return };
    let (mut a, mut b) = (towed_cylinder(), towed_cylinder());
    for g in [&mut plain, &mut profiled] {
        g.set_lazy(true);
    }
    assert!(profiled.set_profiling(Profiling::Kernels));
    let started = std::time::Instant::now();
    let steps = 1_500;
    for _ in 0..steps / 100 {
        profiled.advance(&mut b, 100, &mut [LoadSums::default()]).unwrap();
    }
    let wall = started.elapsed().as_secs_f64();
    for _ in 0..steps / 100 {
        plain.advance(&mut a, 100, &mut [LoadSums::default()]).unwrap();
    }
    let profile = profiled.profile().expect("a profile");
    assert!(plain.profile().is_none(), "no profile unless asked for");
    plain.sync(&mut a).unwrap();
    profiled.sync(&mut b).unwrap();
    assert_eq!(a.particles.positions, b.particles.positions);
    assert_eq!(a.particles.angular_velocities, b.particles.angular_velocities);
    assert_eq!(a.broken, b.broken);
    assert_eq!(a.crushed_away(), b.crushed_away());
    assert_eq!(a.energy, b.energy);
    eprintln!(
        "{} elements, {} bonds, {steps} steps in {wall:.2} s profiled: {profile:#?}",
        b.particles.len(),
        b.bonds.len()
    );
    let host = |name: &str| profile.host.iter().find(|h| h.name == name);
    let host_sum: f64 = profile.host.iter().map(|h| h.seconds).sum();
    assert!(host_sum <= wall, "the host's parts take {host_sum} s of a {wall} s run");
    assert!(host("waiting for batches").is_some_and(|h| h.seconds > 0.0 && h.count >= steps / 100));
    for (event, happened) in [
        ("list rebuilds", b.neighbours.builds > 1),
        ("locality reorders", profiled.device_reorders() > 0),
        ("candidate searches", profiled.device_searches() > 0),
        ("bond failures", !b.breaks.is_empty()),
    ] {
        assert!(happened, "the tow has {event}");
        assert!(host(event).is_some_and(|h| h.count > 0 && h.seconds > 0.0), "{event} booked");
    }
    if !profiled.times_kernels() {
        assert!(profile.kernels.is_empty(), "no kernel times without the device's timestamps");
        return;
    }
    let kernels: f64 = profile.kernels.iter().map(|k| k.seconds).sum();
    assert!(kernels > 0.0 && kernels <= wall, "the kernels take {kernels} s of a {wall} s run");
    // Each step's kernels ran at least once a step (a batch that halts records its later
    // steps, which return at once); those with no items (the contacts, before any) did not.
    for name in ["kick_drift", "bonds", "gather", "mesh_load", "kick_structures", "end_of_step"] {
        let k = profile.kernels.iter().find(|k| k.name == name).unwrap_or_else(|| panic!("{name} timed"));
        assert!(k.count >= steps && k.seconds > 0.0, "{name}: {} dispatches in {steps} steps", k.count);
    }
    // After an event the batches are cut short: the steps recorded after a halt, which only
    // return, are fewer than those that stepped (there were ten times as many when every
    // batch recorded up to the next load sample).
    let opened = profile.kernels.iter().find(|k| k.name == "kick_drift").map_or(0, |k| k.count);
    assert!(opened <= 2 * steps, "{opened} dispatches of kick_drift in {steps} steps");
}

/// 2,000 steps of the towed cylinder on both backends; returns the elements crushed away and
/// the steps with bonds failing in tension or shear.
fn compare_towed_cylinder(crushing_strength: Option<f64>) -> (u64, u64) {
    let Some(mut gpu) = harness::gpu() else { return (1, 1) };
    let build = || {
        let mut w = towed_cylinder();
        w.material.crushing_strength = crushing_strength;
        w
    };
    let (mut on_cpu, mut on_gpu) = (build(), build());
    let (mut loads_cpu, mut loads_gpu) = (Vec::new(), Vec::new());
    gpu.set_lazy(true);
    for _ in 0..20 {
        let (mut a, mut b) = ([LoadSums::default()], [LoadSums::default()]);
        CpuStepper.advance(&mut on_cpu, 100, &mut a).unwrap();
        gpu.advance(&mut on_gpu, 100, &mut b).unwrap();
        loads_cpu.push(a[0]);
        loads_gpu.push(b[0]);
    }
    eprintln!(
        "2000 steps: {} bonds broken on the CPU, {} on the GPU; {} neighbour builds",
        on_cpu.broken, on_gpu.broken, on_gpu.neighbours.builds
    );
    assert!(on_cpu.broken > 0, "the cylinder breaks the sheet");
    let scale = loads_cpu.iter().map(|l| l.force.length()).fold(0.0, f64::max);
    assert!(scale > 0.0, "the cylinder meets the ice");
    let worst = loads_cpu.iter().zip(&loads_gpu).map(|(a, b)| (a.force - b.force).length()).fold(0.0, f64::max);
    eprintln!("load sums: largest {scale:.4e} N·steps, largest CPU–GPU difference {worst:.3e}");
    assert_eq!(on_cpu.broken, on_gpu.broken);
    // The lists are rebuilt at the same steps (98 times without crushing): the reference
    // positions the device takes after each rebuild are the host's.
    assert_eq!(on_cpu.neighbours.builds, on_gpu.neighbours.builds, "neighbour builds");
    eprintln!("{} of the {} lists built on the device", gpu.device_builds(), on_gpu.neighbours.builds);
    // The crushing run's lists are built once (nothing moves half the skin); the breaking
    // run rebuilds them on the device.
    assert!(crushing_strength.is_some() || gpu.device_builds() > 0, "the device built lists");
    // The state stayed on the device (a lazy stepper) through the crushing: each element
    // crushed away brings back only the crushing's log, where it brought back about a third of
    // the state. A reorder brings back the positions.
    let down = gpu.traffic().downloaded;
    let state = 72 * on_gpu.particles.len() as u64;
    eprintln!("{down} bytes came down in 2,000 steps ({} reorders); the state is {state} bytes", gpu.device_reorders());
    assert!(gpu.device_reorders() > 0 || down < state, "{down} bytes came down, more than the state's {state}");
    gpu.sync(&mut on_gpu).unwrap();
    let force_scale = on_cpu.particles.forces.iter().map(|f| f.length()).fold(0.0, f64::max);
    lists_agree(&on_cpu, &on_gpu, force_scale, crushing_strength.is_none());
    candidates_agree(&on_cpu, &on_gpu, force_scale);
    // Every search after the first (the host's, at the first upload) is the device's, except
    // after a reorder, where the host has the positions.
    eprintln!("{} candidate searches on the device", gpu.device_searches());
    assert!(gpu.device_searches() > 10, "the device found the candidates");
    assert!(worst <= 1e-6 * scale, "load sums differ by {worst:.3e} of {scale:.3e}");
    let moved = on_cpu
        .particles
        .positions
        .iter()
        .zip(&on_gpu.particles.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(moved <= 1e-9, "positions differ by {moved:.3e} m");
    assert_eq!(on_cpu.structures[0].position, on_gpu.structures[0].position);
    assert_eq!(on_cpu.crushed_away(), on_gpu.crushed_away());
    // The failure records: the same bonds at the same steps, in the same order, those of the
    // elements crushed away at the start of the step that crushed them, as World::step has it.
    assert_eq!(on_cpu.breaks.len(), on_gpu.breaks.len());
    for (a, b) in on_cpu.breaks.iter().zip(&on_gpu.breaks) {
        assert_eq!((a.time, a.labels, a.mode), (b.time, b.labels, b.mode), "a failure record");
        assert!(a.position.distance(b.position) <= 1e-9, "failure at {} m and {} m", a.position, b.position);
    }
    let kinds = |w: &World| w.particles.kinds.clone();
    assert_eq!(kinds(&on_cpu), kinds(&on_gpu));
    // Where the ice crushes, the bonds go with the elements crushed away, and crushing books
    // what they held.
    let mut busy = vec!["work", "bond damping", "contact damping", "friction", "drag"];
    busy.push(if crushing_strength.is_some() { "crushing" } else { "fracture" });
    ledgers_agree(&on_cpu, &on_gpu, &busy);
    eprintln!("crushed away: {:?}", on_cpu.crushed_away());
    // A step whose bonds fail moves only the failures' pairs, with crushing or without, one
    // that crushes elements away only what the host reads for it and the entries it changed,
    // and a reorder only the orders: the whole state goes up at the first advance alone.
    let mut failing: Vec<u64> =
        on_cpu.breaks.iter().filter(|b| b.mode != BreakMode::Crushing).map(|b| b.time.to_bits()).collect();
    failing.dedup();
    let (failing, crushed) = (failing.len() as u64, on_cpu.crushed_away().0);
    let (reorders, uploads) = (gpu.device_reorders(), gpu.whole_uploads());
    eprintln!(
        "{failing} steps with failures in tension or shear, {reorders} reorders on the device: {uploads} uploads of \
         the whole state"
    );
    // Every twentieth rebuild reorders (the first one, in World::prepare, is the host's).
    assert_eq!(reorders, (on_gpu.neighbours.builds - 1) / 20, "the device follows every reorder");
    assert_eq!(uploads, 1, "failures, crushing and reorders do not move the whole state");
    (crushed, failing)
}

#[test]
fn the_standard_problem_agrees_with_the_cpu_after_two_thousand_steps() {
    let Some(mut gpu) = harness::gpu() else { return };
    let (nx, ny) = icetank_core::bench::cells_for(3000);
    let (mut on_cpu, mut on_gpu) =
        (icetank_core::bench::standard_problem(nx, ny), icetank_core::bench::standard_problem(nx, ny));
    let plan = icetank_gpu::GpuStepper::memory_plan(&on_gpu);
    let (mut a, mut b) = ([LoadSums::default()], [LoadSums::default()]);
    CpuStepper.advance(&mut on_cpu, 2000, &mut a).unwrap();
    gpu.advance(&mut on_gpu, 2000, &mut b).unwrap();
    assert_eq!(on_cpu.broken, on_gpu.broken, "the same bonds fail");
    // The plan made before the first step holds what the device's allocator holds after
    // 2,000 steps, to the scratch of searches and builds that have not run.
    let held = gpu.memory_held().expect("Vulkan's allocator reports what it holds");
    let own = held.allocated - held.internal;
    eprintln!("device memory: {own} bytes allocated after 2,000 steps, {} planned", plan.total());
    assert!(
        own <= plan.total() && own as f64 >= 0.9 * plan.total() as f64,
        "{own} bytes held, {} planned",
        plan.total()
    );
    // The bonds' buffers of three floats a bond are the largest, four of one size: which of
    // them the allocator names depends on its padding.
    let bonds = ["BondShear", "BondBend", "BondForce", "BondTorque"];
    assert!(bonds.contains(&plan.largest().0) && bonds.contains(&held.largest.0.as_str()), "{held:?}, {plan:?}");
    assert!(held.largest.1.abs_diff(plan.largest().1) <= 256, "to the allocator's alignment: {held:?}, {plan:?}");
    let moved = on_cpu
        .particles
        .positions
        .iter()
        .zip(&on_gpu.particles.positions)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max);
    let (la, lb) = (on_cpu.structures[0].load.force, on_gpu.structures[0].load.force);
    eprintln!(
        "standard problem, {} elements, {} bonds broken: positions within {moved:.3e} m, load {la} vs {lb} N",
        on_cpu.particles.len(),
        on_cpu.broken
    );
    assert!(la.length() > 0.0, "the cylinder presses on the ice");
    assert!(moved <= 1e-9, "positions differ by {moved:.3e} m");
    assert!((la - lb).length() <= 1e-6 * la.length(), "load {la} vs {lb}");
    assert!((a[0].force - b[0].force).length() <= 1e-6 * a[0].force.length());
}

/// Past 65,535 workgroups a dispatch lays its workgroups out in rows (`groups` in device.rs,
/// `item` in scalar.wgsl): the bond pass does from 4,194,304 bonds, as the Wass bow's `paper`
/// preset at h = 0.03 m (809,576 elements) has. The standard problem of 820,000 elements has
/// more bonds than that; after 20 steps its forces agree with the CPU's to rounding, which a
/// bond missed or counted twice would not. Ignored in the suite (minutes on lavapipe, a
/// few GB of host memory): `bench/gpu-check.sh run` runs it on a GPU, or
/// `cargo test --release -p icetank-gpu -- --ignored rows`.
#[test]
#[ignore = "paper scale: minutes on lavapipe; bench/gpu-check.sh runs it"]
fn at_paper_scale_the_bond_pass_in_rows_of_workgroups_agrees_with_the_cpu() {
    let Some(mut gpu) = harness::gpu() else { return };
    let (nx, ny) = icetank_core::bench::cells_for(820_000);
    let (mut on_cpu, mut on_gpu) =
        (icetank_core::bench::standard_problem(nx, ny), icetank_core::bench::standard_problem(nx, ny));
    let rows_from = 65_535 * 64;
    assert!(on_cpu.bonds.len() > rows_from, "{} bonds: the bond pass takes one row", on_cpu.bonds.len());
    let (mut a, mut b) = ([LoadSums::default()], [LoadSums::default()]);
    CpuStepper.advance(&mut on_cpu, 20, &mut a).unwrap();
    gpu.advance(&mut on_gpu, 20, &mut b).unwrap();
    let largest = |x: &[Vec3]| x.iter().map(|f| f.length()).fold(0.0, f64::max);
    let (force, torque) = (largest(&on_cpu.particles.forces), largest(&on_cpu.particles.torques));
    let differ = |x: &[Vec3], y: &[Vec3]| x.iter().zip(y).map(|(p, q)| p.distance(*q)).fold(0.0, f64::max);
    let forces = differ(&on_cpu.particles.forces, &on_gpu.particles.forces);
    let torques = differ(&on_cpu.particles.torques, &on_gpu.particles.torques);
    let moved = differ(&on_cpu.particles.positions, &on_gpu.particles.positions);
    eprintln!(
        "{} elements, {} bonds: forces within {forces:.3e} of {force:.3e} N, torques within {torques:.3e} of \
         {torque:.3e} N m, positions within {moved:.3e} m",
        on_cpu.particles.len(),
        on_cpu.bonds.len()
    );
    assert!(force > 0.0 && torque > 0.0, "the bonds carry the sheet's weight");
    assert!(forces <= 1e-9 * force, "forces differ by {forces:.3e} N");
    assert!(torques <= 1e-9 * torque, "torques differ by {torques:.3e} N m");
    assert!(moved <= 1e-12, "positions differ by {moved:.3e} m");
    assert_eq!(on_cpu.broken, on_gpu.broken);
}

/// The run loop's stepper keeps the state on the device between advances (`set_lazy`): the
/// guards and the extremes read the device's summary of it, the energy balance the device's
/// sums, and the rest comes back on `sync`, with the same bits as a stepper that brings back
/// everything, through candidate searches, list rebuilds and bond failures. A change the caller
/// makes at the same step is taken up after `reload`, as a fresh stepper takes it.
#[test]
fn a_lazy_gpu_stepper_gives_the_same_bits_and_syncs_the_rest_on_demand() {
    let (Some(mut lazy), Some(mut whole)) = (harness::gpu(), harness::gpu()) else { return };
    lazy.set_lazy(true);
    let (mut a, mut b) = (towed_cylinder(), towed_cylinder());
    for _ in 0..9 {
        let (mut la, mut lb) = ([LoadSums::default()], [LoadSums::default()]);
        lazy.advance(&mut a, 100, &mut la).unwrap();
        whole.advance(&mut b, 100, &mut lb).unwrap();
        assert_eq!(la, lb, "load sums at step {}", a.steps);
        assert_eq!(a.broken, b.broken);
        let (seen, expected) = (lazy.motion_extremes(&mut a).unwrap(), b.motion_extremes());
        for (what, x, y) in [("fastest", seen.fastest, expected.fastest), ("highest", seen.highest, expected.highest)] {
            let ((x, i), (y, j)) = (x.unwrap(), y.unwrap());
            assert_eq!(i, j, "the {what} element at step {}", a.steps);
            assert!((x - y).abs() <= 1e-12 * y.abs(), "the {what} element's value: {x:e} against {y:e}");
        }
    }
    assert!(b.broken > 0 && b.neighbours.builds > 1, "failures and rebuilds happened");
    let (t_lazy, t_whole) = (lazy.traffic(), whole.traffic());
    eprintln!("9 advances of 100 steps: lazy {t_lazy:?}, whole {t_whole:?} bytes");
    assert_eq!(t_lazy.uploaded, t_whole.uploaded, "neither takes the state up again between advances");
    // Each of the whole stepper's advances also brings back the motion and forces (72 + 48
    // bytes an element), the bond state and outputs (56 + 48 a bond): the lazy one leaves them
    // on the device.
    let left_on_device = 9 * (120 * a.particles.len() + 104 * a.bonds.len()) as u64;
    assert!(
        t_whole.downloaded - t_lazy.downloaded >= left_on_device,
        "the lazy stepper reads back less by at least {left_on_device} bytes: {t_lazy:?} against {t_whole:?}"
    );
    assert_ne!(a.particles.forces, b.particles.forces, "the forces stayed on the device");
    assert_ne!(a.particles.velocities, b.particles.velocities, "the motion stayed on the device");
    // The energy balance is summed on the device: only the ledger and the three sums come back.
    let before = lazy.traffic();
    let held = lazy.energy_state(&mut a).unwrap();
    let down = lazy.traffic().downloaded - before.downloaded;
    assert!(down <= 80, "the energy balance brings back {down} bytes");
    assert_eq!(a.energy, b.energy, "the energy ledger comes back for the energy balance");
    let on_host = b.energy_state();
    eprintln!("energy held, host against device (J): {on_host:?} / {held:?}");
    harness::assert_energy_close(held, on_host, "the lazy stepper's");
    assert!(held.kinetic > 0.0 && held.elastic > 0.0, "the towed sheet moves and is strained: {held:?}");
    assert_eq!(lazy.energy_state(&mut a).unwrap(), held, "the device sums in a fixed order");
    assert_ne!(a.particles.forces, b.particles.forces, "the forces stayed on the device");
    let listed = a.neighbours.contacts.len();
    lazy.sync(&mut a).unwrap();
    assert_ne!(a.neighbours.contacts.len(), listed, "the sync brings the device's newer contact list");
    let (on_device, on_host) = (lazy.state_summary(&a).unwrap(), a.state_summary());
    eprintln!("the guards' summary, device against host: {on_device:?} / {on_host:?}");
    assert!(on_host.worst_overlap > 0.0 && on_host.all_finite, "spheres touch: {on_host:?}");
    assert_eq!((on_device.all_finite, on_device.lower, on_device.upper), (true, on_host.lower, on_host.upper));
    assert!((on_device.worst_overlap - on_host.worst_overlap).abs() <= 1e-12, "worst overlap");
    assert!((on_device.kinetic - on_host.kinetic).abs() <= 1e-12 * on_host.kinetic, "kinetic energy");
    assert!((on_device.free_mass - on_host.free_mass).abs() <= 1e-12 * on_host.free_mass, "free mass");
    assert_eq!(on_device.extremes.fastest.map(|f| f.1), on_host.extremes.fastest.map(|f| f.1));
    assert_eq!(on_device.extremes.highest, on_host.extremes.highest);
    assert_eq!(a.particles.positions, b.particles.positions);
    assert_eq!(a.particles.velocities, b.particles.velocities);
    assert_eq!(a.particles.angular_velocities, b.particles.angular_velocities);
    assert_eq!(a.particles.forces, b.particles.forces);
    assert_eq!(a.particles.torques, b.particles.torques);
    for k in 0..a.bonds.len() {
        assert_eq!(a.bonds.states.get(k), b.bonds.states.get(k), "bond {k}");
    }
    assert_eq!(a.bonds.outputs, b.bonds.outputs);
    assert_eq!(a.neighbours.contacts.springs, b.neighbours.contacts.springs);
    assert_eq!(a.neighbours.contacts.outputs, b.neighbours.contacts.outputs);
    assert_eq!(a.structures[0].outputs, b.structures[0].outputs);
    assert_eq!(a.energy, b.energy, "the energy ledger comes back on sync");
    // After a sync the device still holds the world's state (whose list is the device's now):
    // the run goes on without taking the whole state up again.
    let uploads = lazy.whole_uploads();
    lazy.advance(&mut a, 100, &mut []).unwrap();
    whole.advance(&mut b, 100, &mut []).unwrap();
    assert_eq!(lazy.whole_uploads(), uploads, "a synced run goes on from the device's state");
    lazy.sync(&mut a).unwrap();
    assert_eq!(a.particles.positions, b.particles.positions);

    // The same change to both worlds at the same step.
    for w in [&mut a, &mut b] {
        for f in w.particles.external_forces.iter_mut() {
            *f = Vec3::new(0.0, 0.0, -0.02);
        }
    }
    lazy.reload();
    let Some(mut fresh) = harness::gpu() else { return };
    lazy.advance(&mut a, 200, &mut []).unwrap();
    fresh.advance(&mut b, 200, &mut []).unwrap();
    lazy.sync(&mut a).unwrap();
    assert_eq!(a.particles.positions, b.particles.positions, "after reload the change is taken up");
}

/// A tight block of 1,210 spheres whose every contact is crushed to the spheres' radius: every
/// element is crushed away in the first step, more than the crushing's log holds at first
/// (1,024 records). The device grows its log and crushes the CPU's elements away, booking
/// what they held.
#[test]
fn a_step_that_crushes_more_elements_than_the_log_holds_crushes_them_all() {
    let Some(mut gpu) = harness::gpu() else { return };
    let r = 0.005;
    let block = || {
        let material = ContactMaterial {
            modulus: 7.5e6,
            poisson: 0.3,
            friction: 0.4,
            restitution: 0.3,
            crushing_strength: Some(1e9),
        };
        let params = WorldParameters { dt: 1e-5, skin: 0.1 * r, ..Default::default() };
        let mut w = World::new(params, unbreakable_bonds(0.0), material);
        let volume = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        for (x, y, z) in (0..11).flat_map(|x| (0..11).flat_map(move |y| (0..10).map(move |z| (x, y, z)))) {
            let at = Vec3::new(x as f64, y as f64, z as f64) * (1.99 * r) + Vec3::new(0.0, 0.0, 0.1);
            let spec =
                ParticleSpec { position: at, radius: r, volume, density: 920.0, kind: ParticleKind::Free, floe: 0 };
            let i = w.particles.push(spec);
            w.particles.velocities[i] = Vec3::new((i as f64 * 0.9).sin(), 0.0, 0.1) * 0.2;
        }
        w.prepare();
        w.neighbours.contacts.crushed.iter_mut().for_each(|c| *c = 2.0 * r);
        w
    };
    let (mut on_cpu, mut on_gpu) = (block(), block());
    CpuStepper.advance(&mut on_cpu, 1, &mut []).unwrap();
    gpu.advance(&mut on_gpu, 1, &mut []).unwrap();
    let (gone, mass) = on_cpu.crushed_away();
    eprintln!("{gone} elements crushed away in one step ({mass} kg)");
    assert_eq!(gone, on_cpu.particles.len() as u64, "every element is crushed away");
    assert!(gone > 1024, "more elements than the log holds at first");
    assert_eq!(on_gpu.crushed_away(), (gone, mass));
    assert_eq!(on_cpu.particles.kinds, on_gpu.particles.kinds);
    ledgers_agree(&on_cpu, &on_gpu, &["crushing"]);
}

/// Loose spheres of three sizes, thrown into a box with friction and pushed sideways each by a
/// load of its own: no bonds, many contacts that slide and stick, and lists rebuilt every few
/// dozen steps (a reorder every twentieth).
fn loose_heap() -> World {
    let bonds = unbreakable_bonds(0.0);
    let material =
        ContactMaterial { modulus: 7.5e6, poisson: 0.3, friction: 0.4, restitution: 0.3, crushing_strength: None };
    let r = 0.005;
    let params = WorldParameters { dt: 1e-5, skin: 0.1 * r, ..Default::default() };
    let mut w = World::new(params, bonds, material);
    let mut k = 0;
    for x in 0..10 {
        for y in 0..10 {
            for z in 0..6 {
                let radius = r * [0.8, 1.0, 1.15][k % 3];
                let at = Vec3::new(x as f64, y as f64, z as f64) * (2.4 * r);
                let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
                let spec =
                    ParticleSpec { position: at, radius, volume, density: 920.0, kind: ParticleKind::Free, floe: 0 };
                let i = w.particles.push(spec);
                let s = (k as f64 * 1.3).sin();
                w.particles.velocities[i] = Vec3::new(0.3 * s, -0.25 * (k as f64 * 0.7).cos(), -0.2);
                // An applied load of its own on each element, which follows it through the
                // reorders: a fifth of its weight at most, sideways.
                let weight = 920.0 * volume * 9.81;
                w.particles.external_forces[i] = Vec3::new(0.2 * weight * s, 0.0, 0.0);
                k += 1;
            }
        }
    }
    let far = 23.0 * r;
    for (point, normal) in [
        (Vec3::new(0.0, 0.0, -1.2 * r), Vec3::Z),
        (Vec3::new(-1.2 * r, 0.0, 0.0), Vec3::X),
        (Vec3::new(far, 0.0, 0.0), -Vec3::X),
        (Vec3::new(0.0, -1.2 * r, 0.0), Vec3::Y),
        (Vec3::new(0.0, far, 0.0), -Vec3::Y),
    ] {
        w.planes.push(Plane { point, normal, friction: 0.4 });
    }
    w
}

/// Over 1,500 steps the device's lists are the CPU's, pair for pair; over 5,000 a GPU run
/// whose lists the device builds is bit for bit one whose lists the host builds (by then the
/// flow has amplified the backends' rounding differences to about a micrometre).
#[test]
fn the_device_builds_the_cpus_contact_lists_for_a_loose_heap() {
    let Some(mut gpu) = harness::gpu() else { return };
    let (mut on_cpu, mut on_gpu) = (loose_heap(), loose_heap());
    harness::run(&mut CpuStepper, &mut on_cpu, 1500, 100);
    harness::run(&mut gpu, &mut on_gpu, 1500, 100);
    let moved = on_cpu
        .particles
        .positions
        .iter()
        .zip(&on_gpu.particles.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    eprintln!(
        "loose heap, {} elements: {} lists ({} on the device), {} contacts, positions within {moved:.3e} m",
        on_cpu.particles.len(),
        on_cpu.neighbours.builds,
        gpu.device_builds(),
        on_cpu.neighbours.contacts.len()
    );
    assert_eq!(on_cpu.neighbours.builds, on_gpu.neighbours.builds, "neighbour builds");
    assert!(gpu.device_builds() >= 10, "the device built most lists: {}", gpu.device_builds());
    assert!(moved <= 1e-9, "positions differ by {moved:.3e} m");
    let force_scale = on_cpu.particles.forces.iter().map(|f| f.length()).fold(0.0, f64::max);
    lists_agree(&on_cpu, &on_gpu, force_scale, true);
    // The walls' springs too, which the device carried through its own plane lists.
    let springs =
        on_cpu.plane_springs.iter().zip(&on_gpu.plane_springs).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
    assert!(springs <= 1e-6 * force_scale, "plane springs differ by {springs:.3e} N");
    ledgers_agree(&on_cpu, &on_gpu, &["work", "contact damping", "friction"]);

    let Some(mut host_built) = harness::gpu() else { return };
    host_built.build_lists_on_host(true);
    let mut by_host = on_gpu.clone();
    harness::run(&mut gpu, &mut on_gpu, 3500, 100);
    harness::run(&mut host_built, &mut by_host, 3500, 100);
    assert_eq!(host_built.device_builds(), 0);
    assert!(on_gpu.neighbours.builds > 80, "{} lists", on_gpu.neighbours.builds);
    // The device followed the reorders of the host's order (the host-built run reordered its
    // copy of the world and uploaded it whole) and built every list.
    assert!(gpu.device_reorders() >= 4, "{} reorders on the device", gpu.device_reorders());
    assert_eq!(gpu.device_builds(), on_gpu.neighbours.builds - 1, "lists the device built");
    assert_eq!(gpu.whole_uploads(), 1, "the whole state went up once");
    assert_eq!(on_gpu.particles.labels, by_host.particles.labels, "the same order");
    assert_eq!(on_gpu.particles.positions, by_host.particles.positions, "device-built against host-built lists");
    assert_eq!(on_gpu.particles.angular_velocities, by_host.particles.angular_velocities);
    assert_eq!(on_gpu.neighbours.contacts.a, by_host.neighbours.contacts.a);
    assert_eq!(on_gpu.neighbours.contacts.springs, by_host.neighbours.contacts.springs);
    let sliding = on_gpu.plane_springs.iter().filter(|s| s.length() > 0.0).count();
    eprintln!("{sliding} springs on the walls");
    assert!(sliding >= 10, "the walls carry friction: {sliding} springs");
    assert_eq!(on_gpu.plane_springs, by_host.plane_springs, "the device's plane lists against the host's");
    assert_eq!(on_gpu.energy, by_host.energy);
}

/// The guards of a lazy GPU run (on the device's summary of the state) stop it at the step
/// the CPU's stop it, with the CPU's message: an element that leaves the tank's bounds, and a
/// sheet whose kinetic energy jumps; a calm heap passes them, and its extremes are the CPU's.
#[test]
fn the_guards_stop_a_lazy_gpu_run_where_they_stop_the_cpu() {
    let Some(mut gpu) = harness::gpu() else { return };
    gpu.set_lazy(true);
    let escape = |w: &mut World| {
        let top =
            (0..w.particles.len()).max_by(|&i, &j| w.particles.positions[i].z.total_cmp(&w.particles.positions[j].z));
        let top = top.unwrap();
        let z = w.particles.positions[top].z;
        w.params.bounds = Some((Vec3::splat(-1.0), Vec3::new(1.0, 1.0, z + 0.005)));
        w.particles.velocities[top] = Vec3::new(0.0, 0.0, 10.0);
    };
    let jump = |w: &mut World| w.particles.velocities.iter_mut().for_each(|v| *v *= 20.0);
    for (what, disturb) in
        [("left the tank", &escape as &dyn Fn(&mut World)), ("kinetic energy of the ice jumped", &jump)]
    {
        let mut errors = Vec::new();
        for stepper in [&mut CpuStepper as &mut dyn Stepper, &mut gpu] {
            let mut w = loose_heap();
            for _ in 0..2 {
                stepper.advance(&mut w, 100, &mut []).unwrap();
            }
            let (seen, expected) = (stepper.motion_extremes(&mut w).unwrap(), {
                stepper.sync(&mut w).unwrap();
                w.motion_extremes()
            });
            assert_eq!(seen.fastest.map(|f| f.1), expected.fastest.map(|f| f.1), "{}", stepper.backend());
            assert_eq!(seen.highest.map(|f| f.1), expected.highest.map(|f| f.1), "{}", stepper.backend());
            disturb(&mut w);
            stepper.reload();
            let stopped = (0..10).find_map(|_| stepper.advance(&mut w, 100, &mut []).err());
            let e = stopped.unwrap_or_else(|| panic!("{}: the {what} guard stops the run", stepper.backend()));
            eprintln!("{}: {e}", stepper.backend());
            errors.push(e.to_string());
        }
        assert!(errors[0].contains(what), "{what}: {}", errors[0]);
        assert_eq!(errors[0], errors[1], "the same step, element and message on both backends");
    }
}

/// A state that blows up is stopped at the step the CPU stops it, with the CPU's error: an
/// element whose velocity turns non-finite makes the next step's rebuild check the state.
#[test]
fn a_non_finite_element_stops_both_backends_at_the_same_step() {
    let Some(mut gpu) = harness::gpu() else { return };
    let mut errors = Vec::new();
    for stepper in [&mut CpuStepper as &mut dyn Stepper, &mut gpu] {
        let mut w = loose_heap();
        harness::run(stepper, &mut w, 200, 100);
        stepper.sync(&mut w).unwrap();
        w.particles.velocities[37] = Vec3::new(f64::NAN, 0.0, 0.0);
        stepper.reload();
        let e = stepper.advance(&mut w, 300, &mut []).expect_err("a non-finite velocity stops the run");
        eprintln!("{}: {e}", stepper.backend());
        errors.push(e.to_string());
    }
    assert!(errors[0].contains("non-finite"), "{}", errors[0]);
    assert_eq!(errors[0], errors[1], "the same step, element and message on both backends");
}

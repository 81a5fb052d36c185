//! Invariants of the engine: action–reaction, the reference state, thread-count determinism.

mod common;

use common::*;
use icetank_core::lattice::{add_bonded_sites, hcp_cells};
use icetank_core::particles::ParticleKind;
use icetank_core::structures::{Motion, Structure, shapes};
use icetank_core::water::Water;
use icetank_core::{Plane, Vec3, World};
use proptest::prelude::*;

/// Sum of forces and of moments about the origin over all particles.
fn resultants(w: &World) -> (Vec3, Vec3) {
    let p = &w.particles;
    let mut f = Vec3::ZERO;
    let mut m = Vec3::ZERO;
    for i in 0..p.len() {
        f += p.forces[i];
        m += p.torques[i] + p.positions[i].cross(p.forces[i]);
    }
    (f, m)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// A bonded pair and an unbonded touching pair, in random relative motion: the internal
    /// forces and moments sum to zero to rounding (Newton's third law, angular momentum).
    #[test]
    fn pair_forces_obey_action_reaction(
        dx in -2e-4f64..2e-4, dy in -2e-4f64..2e-4, dz in -2e-4f64..2e-4,
        v in prop::array::uniform3(-0.05f64..0.05),
        wa in prop::array::uniform3(-5.0f64..5.0),
        wb in prop::array::uniform3(-5.0f64..5.0),
        bonded in any::<bool>(),
    ) {
        let r = 0.01;
        let mut w = world(1e-5, Vec3::ZERO, 1e12, 0.3, 0.5);
        let a = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Free);
        let b = sphere(&mut w, Vec3::new(2.0 * r - 1e-4 + dx, dy, dz), r, ParticleKind::Free);
        if bonded {
            let d = w.particles.positions[b].length();
            w.bonds.push(a as u32, b as u32, d);
        }
        w.particles.velocities[b] = Vec3::from_array(v);
        w.particles.angular_velocities[a] = Vec3::from_array(wa);
        w.particles.angular_velocities[b] = Vec3::from_array(wb);
        for _ in 0..20 {
            w.step().unwrap();
            let (f, m) = resultants(&w);
            let scale = w.particles.forces[0].length().max(1e-9);
            prop_assert!(f.length() <= 1e-12 * scale, "net force {f}");
            prop_assert!(m.length() <= 1e-10 * scale * r, "net moment {m}");
        }
    }
}

fn sheet_world(threads_note: &str) -> World {
    let _ = threads_note;
    let r = 0.01;
    let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 30e3, 0.2, 0.3);
    w.bond_parameters.damping_ratio = 0.05;
    w.water = Some(Water::default());
    w.planes.push(Plane { point: Vec3::new(0.0, 0.0, -0.5), normal: Vec3::Z, friction: 0.3 });
    let sites = hcp_cells(24, 8, r, 3);
    let rep = add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, 3, 920.0, 0.0, Vec3::new(0.0, 0.0, -0.04), 0);
    assert!(rep.n_particles > 1000, "multi-chunk passes");
    // Clamp the far end; strike the near edge with a fast cylinder.
    for i in 0..w.particles.len() {
        if w.particles.positions[i].x > 0.44 {
            w.particles.kinds[i] = ParticleKind::Clamped;
        }
    }
    let mesh = shapes::cylinder(0.06, -0.1, 0.1, 24);
    let motion = Motion::Tow { velocity: Vec3::new(2.0, 0.0, 0.0), start: 0.0, ramp: 0.0 };
    w.structures.push(Structure::new("striker", mesh, Vec3::new(-0.035, 0.14, 0.0), motion, 0.15));
    w.params.reorder_every = 3;
    w
}

#[test]
fn reference_state_carries_no_bond_force() {
    let mut w = sheet_world("");
    w.params.gravity = Vec3::ZERO;
    w.water = None;
    w.prepare();
    for o in &w.bonds.outputs {
        assert_eq!(o.force_on_a, Vec3::ZERO);
        assert_eq!(o.torque_on_a, Vec3::ZERO);
    }
    assert!(w.particles.forces.iter().all(|f| *f == Vec3::ZERO));
}

/// The host's part of a reordering rebuild for a stepper whose device builds the list
/// (`World::record_reordering_rebuild`) renumbers the world as `World::rebuild_neighbours`
/// does, and the renumbering it returns is the one it applied: what a device follows.
#[test]
fn a_reordering_rebuild_recorded_for_a_device_renumbers_the_world_as_the_rebuild_does() {
    let mut w = sheet_world("");
    w.run_steps(300).unwrap();
    while !w.reorder_due() {
        w.rebuild_neighbours().unwrap();
    }
    // Some of the history to carry: the contacts' springs and the bonds' state.
    assert!(w.neighbours.contacts.springs.iter().any(|s| *s != Vec3::ZERO), "contacts hold springs");
    let before = w.clone();
    let mut on_host = w.clone();
    on_host.rebuild_neighbours().unwrap();
    let r = w.record_reordering_rebuild();
    assert!(!w.reorder_due(), "the rebuild is counted");
    assert_eq!(w.neighbours.builds, on_host.neighbours.builds, "builds counted");
    // The orders are each other's inverse, and the world follows them.
    let n = before.particles.len();
    assert_ne!(r.order, (0..n as u32).collect::<Vec<u32>>(), "the sort moves elements");
    for (k, &old) in r.order.iter().enumerate() {
        assert_eq!(r.new_slot[old as usize], k as u32);
        assert_eq!(w.particles.labels[k], before.particles.labels[old as usize]);
        assert_eq!(w.particles.positions[k], before.particles.positions[old as usize]);
        assert_eq!(w.particles.velocities[k], before.particles.velocities[old as usize]);
    }
    for (k, &old) in r.bond_order.iter().enumerate() {
        let old = old as usize;
        let (x, y) = (r.new_slot[before.bonds.a[old] as usize], r.new_slot[before.bonds.b[old] as usize]);
        assert_eq!((w.bonds.a[k], w.bonds.b[k]), (x.min(y), x.max(y)));
        assert_eq!(w.bonds.rest_lengths[k], before.bonds.rest_lengths[old]);
        assert_eq!(w.bonds.intact[k], before.bonds.intact[old]);
    }
    // The contacts keep their places, with their elements' new slots.
    let c = (&w.neighbours.contacts, &before.neighbours.contacts);
    for k in 0..c.1.len() {
        assert_eq!((c.0.a[k], c.0.b[k]), (r.new_slot[c.1.a[k] as usize], r.new_slot[c.1.b[k] as usize]));
        assert_eq!(c.0.springs[k], c.1.springs[k]);
    }
    // The rebuild's renumbering is this one, and with the list built from it the world is
    // the rebuilt one.
    assert_eq!(w.particles.labels, on_host.particles.labels);
    assert_eq!(w.bonds.a, on_host.bonds.a);
    assert_eq!(w.bonds.states, on_host.bonds.states);
    assert_eq!(w.bond_incidence.entries, on_host.bond_incidence.entries);
    assert_eq!(w.neighbours.reference, on_host.neighbours.reference);
    assert!(w.structures.iter().all(|s| s.candidates.built_at.is_none()), "the candidates are due a search");
    let (particles, bonds, incidence) = (w.particles.clone(), w.bonds.clone(), w.bond_incidence.clone());
    w.neighbours.rebuild(&particles, &bonds, &incidence);
    assert_eq!(w.neighbours.contacts.a, on_host.neighbours.contacts.a);
    assert_eq!(w.neighbours.contacts.b, on_host.neighbours.contacts.b);
    assert_eq!(w.neighbours.contacts.springs, on_host.neighbours.contacts.springs);
}

#[test]
fn struck_sheet_is_bit_identical_for_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut w = sheet_world("");
            w.run_steps(2_000).unwrap();
            w
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(one.broken > 0, "the strike breaks bonds");
    assert!(one.structures[0].load.force.x < 0.0 || one.broken > 0);
    assert!(one.neighbours.builds > 1, "lists were rebuilt (and reordered) during the run");
    let bits = |w: &World| -> Vec<u64> {
        let p = &w.particles;
        (0..p.len())
            .flat_map(|i| {
                let (x, v, o) = (p.positions[i], p.velocities[i], p.angular_velocities[i]);
                [x.x, x.y, x.z, v.x, v.y, v.z, o.x, o.y, o.z, p.labels[i] as f64].map(f64::to_bits)
            })
            .collect()
    };
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(one.broken, two.broken);
    assert_eq!(
        one.structures[0].load.force.to_array().map(f64::to_bits),
        two.structures[0].load.force.to_array().map(f64::to_bits)
    );
}

#[test]
fn guards_stop_on_non_finite_state_escape_and_overlap() {
    use icetank_core::EngineError;
    // Non-finite velocity.
    let mut w = world(1e-5, Vec3::ZERO, 1e9, 0.2, 0.3);
    w.params.guard_every = 1;
    let i = sphere(&mut w, Vec3::ZERO, 0.01, ParticleKind::Free);
    w.particles.velocities[i] = Vec3::new(f64::NAN, 0.0, 0.0);
    match w.step() {
        Err(EngineError::NonFinite { label: 0, what, .. }) => {
            assert!(what.contains("position") || what.contains("velocity"))
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
    // Leaving the tank.
    let mut w = world(1e-5, Vec3::ZERO, 1e9, 0.2, 0.3);
    w.params.guard_every = 1;
    w.params.bounds = Some((Vec3::splat(-1.0), Vec3::splat(1.0)));
    let i = sphere(&mut w, Vec3::new(0.99, 0.0, 0.0), 0.01, ParticleKind::Free);
    w.particles.velocities[i] = Vec3::new(100.0, 0.0, 0.0);
    let err = w.run_steps(100).unwrap_err();
    assert!(matches!(err, EngineError::Escaped { label: 0, .. }), "{err:?}");
    assert!(err.to_string().contains("left the tank"));
    // Runaway overlap: two spheres driven into each other far faster than the step allows.
    let mut w = world(1e-4, Vec3::ZERO, 1e9, 0.2, 0.3);
    w.params.guard_every = 1;
    let a = sphere(&mut w, Vec3::new(-0.0101, 0.0, 0.0), 0.01, ParticleKind::Prescribed);
    let b = sphere(&mut w, Vec3::new(0.0101, 0.0, 0.0), 0.01, ParticleKind::Prescribed);
    w.particles.velocities[a] = Vec3::new(20.0, 0.0, 0.0);
    w.particles.velocities[b] = Vec3::new(-20.0, 0.0, 0.0);
    let err = w.run_steps(10).unwrap_err();
    assert!(matches!(err, EngineError::Overlap { .. }), "{err:?}");
    assert!(err.to_string().contains("critical estimate"));
}

/// The guards on a summary of the state (what a GPU sums: `World::guards_pass` on
/// `World::state_summary`) pass exactly where the guards on the state pass, step by step,
/// through an escape, a runaway overlap and an energy jump: each scenario passes at first and
/// trips later.
#[test]
fn the_guards_on_a_summary_of_the_state_agree_with_the_guards_on_it() {
    let agree = |w: &World| {
        let (mut on_summary, mut on_state) = (w.clone(), w.clone());
        let pass = on_summary.guards_pass(&w.state_summary());
        assert_eq!(pass, on_state.check_guards().is_ok(), "step {}: {:?}", w.steps, on_state.check_guards());
        pass
    };
    let escape = || {
        let mut w = world(1e-5, Vec3::ZERO, 1e9, 0.2, 0.3);
        w.params.bounds = Some((Vec3::splat(-1.0), Vec3::splat(1.0)));
        let i = sphere(&mut w, Vec3::new(0.99, 0.0, 0.0), 0.01, ParticleKind::Free);
        w.particles.velocities[i] = Vec3::new(100.0, 0.0, 0.0);
        w
    };
    let overlap = || {
        let mut w = world(1e-4, Vec3::ZERO, 1e9, 0.2, 0.3);
        let a = sphere(&mut w, Vec3::new(-0.0101, 0.0, 0.0), 0.01, ParticleKind::Prescribed);
        let b = sphere(&mut w, Vec3::new(0.0101, 0.0, 0.0), 0.01, ParticleKind::Prescribed);
        w.particles.velocities[a] = Vec3::new(20.0, 0.0, 0.0);
        w.particles.velocities[b] = Vec3::new(-20.0, 0.0, 0.0);
        w
    };
    let jump = || {
        let r = 0.01;
        let mut w = world(1e-5, Vec3::new(0.0, 0.0, -9.81), 1e12, 0.3, 0.5);
        let a = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Free);
        let b = sphere(&mut w, Vec3::new(2.0 * r, 0.0, 0.0), r, ParticleKind::Free);
        w.bonds.push(a as u32, b as u32, 2.0 * r);
        w.particles.velocities[b] = Vec3::new(0.01, 0.0, 0.0);
        w.params.dt = 3.0 * w.critical_time_step();
        w
    };
    for (what, build) in [("escape", &escape as &dyn Fn() -> World), ("overlap", &overlap), ("energy jump", &jump)] {
        let mut w = build();
        w.params.guard_every = u64::MAX;
        w.prepare();
        assert!(agree(&w), "{what}: the guards pass at the start");
        let tripped = (0..5_000).find(|_| {
            w.step().unwrap();
            !agree(&w)
        });
        assert!(tripped.is_some(), "{what}: the guards trip within 5,000 steps");
    }
}

/// A bonded pair stepped above its critical time step: the energy-jump guard stops the run
/// while the state is still finite; the same pair at a fifth of the critical step, falling
/// from rest under gravity, never trips it.
#[test]
fn energy_jump_guard_stops_an_unstable_run_and_only_that() {
    use icetank_core::EngineError;
    let pair = |dt_factor: f64| {
        let r = 0.01;
        let mut w = world(1e-5, Vec3::new(0.0, 0.0, -9.81), 1e12, 0.3, 0.5);
        w.params.guard_every = 10;
        let a = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Free);
        let b = sphere(&mut w, Vec3::new(2.0 * r, 0.0, 0.0), r, ParticleKind::Free);
        w.bonds.push(a as u32, b as u32, 2.0 * r);
        w.particles.velocities[b] = Vec3::new(0.01, 0.0, 0.0);
        w.params.dt = dt_factor * w.critical_time_step();
        w
    };
    let mut stable = pair(0.2);
    stable.run_steps(5_000).expect("a stable step never trips the guard");
    let mut unstable = pair(3.0);
    let err = unstable.run_steps(5_000).unwrap_err();
    match &err {
        EngineError::EnergyJump { before, after, limit, .. } => assert!(after > &(limit * before)),
        other => panic!("expected an energy jump, got {other:?}"),
    }
    assert!(unstable.particles.velocities.iter().all(|v| v.is_finite()), "caught before overflow");
    let text = err.to_string();
    assert!(text.contains("jumped") && text.contains("critical estimate"), "{text}");
}

mod field_properties {
    use icetank_core::lattice::floes::{Field, FieldRequest, generate_field};
    use proptest::prelude::*;

    fn field(seed: u64, c: f64) -> Field {
        generate_field(&FieldRequest {
            region: [0.0, 2.0, -0.6, 0.6],
            side_min: 0.2,
            side_max: 0.5,
            concentration: c,
            gap: 0.002,
            seed,
        })
    }

    /// Two floes overlap when neither's corners are separated on an axis of either square.
    fn separated(a: &[(f64, f64); 4], b: &[(f64, f64); 4]) -> bool {
        [a, b].iter().any(|poly| {
            (0..2).any(|k| {
                let (p, q) = (poly[k], poly[k + 1]);
                let axis = (-(q.1 - p.1), q.0 - p.0);
                let proj = |s: &[(f64, f64); 4]| {
                    s.iter()
                        .map(|v| v.0 * axis.0 + v.1 * axis.1)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| (lo.min(d), hi.max(d)))
                };
                let (a0, a1) = proj(a);
                let (b0, b1) = proj(b);
                a1 <= b0 + 1e-12 || b1 <= a0 + 1e-12
            })
        })
    }

    /// A field that jammed and came out at 0.6909 before jammed floes were put back.
    #[test]
    fn seed_161_at_0_7014_reaches_its_target() {
        let f = field(161, 0.7014);
        assert!((f.concentration - 0.7014).abs() <= 0.01, "reached {}", f.concentration);
    }

    /// Seeds that missed 80 % by more than the 1 % allowed (seed 925 reached 74.2 %) when the
    /// packing put its jammed floes back in the order it met them.
    #[test]
    fn seeds_that_jammed_at_80_percent_reach_it() {
        for seed in [111, 333, 925] {
            let f = field(seed, 0.8);
            assert!((f.concentration - 0.8).abs() <= 0.01, "seed {seed} reached {}", f.concentration);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(6))]

        #[test]
        fn fields_are_packed_inside_without_overlap(seed in 0u64..1000, c in 0.05f64..0.8) {
            let f = field(seed, c);
            prop_assert!((f.concentration - c).abs() <= 0.01, "reached {} for {}", f.concentration, c);
            for (i, a) in f.floes.iter().enumerate() {
                prop_assert!(a.side >= 0.2 - 1e-12 && a.side <= 0.5 + 1e-12);
                for (x, y) in a.corners() {
                    prop_assert!((-1e-9..=2.0 + 1e-9).contains(&x) && (-0.6 - 1e-9..=0.6 + 1e-9).contains(&y));
                }
                for b in &f.floes[i + 1..] {
                    prop_assert!(separated(&a.corners(), &b.corners()));
                }
            }
            let again = field(seed, c);
            prop_assert_eq!(&f, &again, "the seed fixes the field");
            let other = field(seed + 1, c);
            prop_assert!(f != other, "different seeds differ");
        }
    }
}

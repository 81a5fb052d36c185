//! The engine's closed-form physics tests, run through one harness on every stepper: the CPU
//! reference and the GPU (crates/icetank-core/tests/engine_physics.rs holds the CPU-only
//! originals, with more cases).

use crate::harness;

use icetank_core::bonds::{BondParameters, BreakMode};
use icetank_core::lattice::{add_bonded_sites, hcp_block, hcp_cells, thickness_of};
use icetank_core::particles::{ParticleKind, ParticleSpec};
use icetank_core::stepper::Stepper;
use icetank_core::water::Water;
use icetank_core::{ContactMaterial, Plane, Vec3, World, WorldParameters};

const E: f64 = 7.5e6;
const RHO: f64 = 900.0;

fn world(dt: f64, gravity: Vec3, strength: f64, friction: f64, restitution: f64) -> World {
    let bonds = BondParameters {
        modulus: E,
        poisson: 0.3,
        normal_strength: strength,
        shear_strength: strength,
        friction: 0.2,
        radius_multiplier: 1.0,
        damping_ratio: 0.0,
    };
    let material = ContactMaterial { modulus: E, poisson: 0.3, friction, restitution, crushing_strength: None };
    World::new(WorldParameters { dt, gravity, ..Default::default() }, bonds, material)
}

fn sphere(w: &mut World, at: Vec3, r: f64, kind: ParticleKind) -> usize {
    let volume = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    w.particles.push(ParticleSpec { position: at, radius: r, volume, density: RHO, kind, floe: 0 })
}

fn each_stepper(mut test: impl FnMut(&mut dyn Stepper)) {
    for mut s in harness::steppers() {
        eprintln!("--- {}", s.backend());
        test(s.as_mut());
    }
}

#[test]
fn head_on_collision_restitution_matches_configured_e() {
    each_stepper(|st| {
        for e in [0.3, 0.9] {
            let r = 0.01;
            let mut w = world(1e-6, Vec3::ZERO, 1e9, 0.2, e);
            let a = sphere(&mut w, Vec3::new(-0.011, 0.0, 0.0), r, ParticleKind::Free);
            let b = sphere(&mut w, Vec3::new(0.011, 0.0, 0.0), r, ParticleKind::Free);
            let v0 = 0.5;
            w.particles.velocities[a] = Vec3::new(v0, 0.0, 0.0);
            w.particles.velocities[b] = Vec3::new(-v0, 0.0, 0.0);
            harness::run(st, &mut w, 5_000, 1000);
            let (a, b) = (w.slot_of_label(0).unwrap(), w.slot_of_label(1).unwrap());
            assert!(w.particles.positions[a].distance(w.particles.positions[b]) > 2.0 * r, "spheres separated");
            let measured = (w.particles.velocities[b].x - w.particles.velocities[a].x) / (2.0 * v0);
            assert!((measured / e - 1.0).abs() < 0.02, "{}: e = {e}: measured {measured}", st.backend());
            let p = w.particles.velocities[a].x + w.particles.velocities[b].x;
            assert!(p.abs() < 1e-12, "momentum {p}");
            assert!(w.neighbours.builds >= 2, "the list was rebuilt as the spheres closed in");
        }
    });
}

/// Three bonded spheres (a rigid triangle: it cannot roll) on a plane, gravity tilted by θ:
/// the acceleration over 0.08 s after 0.08 s (4,000 steps each) and the mean speed then.
fn slide_on_incline(st: &mut dyn Stepper, theta_deg: f64, mu: f64) -> (f64, f64) {
    let r = 0.01;
    let th = theta_deg.to_radians();
    let g = 9.81;
    let mut w = world(2e-5, Vec3::new(g * th.sin(), 0.0, -g * th.cos()), 1e12, 0.2, 0.3);
    w.planes.push(Plane { point: Vec3::ZERO, normal: Vec3::Z, friction: mu });
    let s3 = 3f64.sqrt();
    for p in [Vec3::new(0.0, 0.0, r), Vec3::new(2.0 * r, 0.0, r), Vec3::new(r, s3 * r, r)] {
        sphere(&mut w, p, r, ParticleKind::Free);
    }
    w.bonds.push(0, 1, 2.0 * r);
    w.bonds.push(1, 2, 2.0 * r);
    w.bonds.push(0, 2, 2.0 * r);
    w.bond_parameters.damping_ratio = 0.2;
    let mean_vx = |w: &World| w.particles.velocities.iter().map(|v| v.x).sum::<f64>() / 3.0;
    harness::run(st, &mut w, 4_000, 2_000);
    let (t1, v1) = (w.time, mean_vx(&w));
    harness::run(st, &mut w, 4_000, 2_000);
    ((mean_vx(&w) - v1) / (w.time - t1), mean_vx(&w))
}

#[test]
fn block_on_incline_sticks_below_friction_angle_and_slides_above() {
    each_stepper(|st| {
        let mu: f64 = 0.3;
        let critical = mu.atan().to_degrees();
        let (_, v) = slide_on_incline(st, critical - 3.0, mu);
        assert!(v.abs() < 1e-9, "sticks below atan μ: v = {v}");
        let theta = critical + 10.0;
        let (a, _) = slide_on_incline(st, theta, mu);
        let th = theta.to_radians();
        let expect = 9.81 * (th.sin() - mu * th.cos());
        // Coulomb's limit to rounding: the CPU is within 4e-10 of it.
        assert!((a / expect - 1.0).abs() < 1e-6, "θ = {theta}: a = {a}, expected {expect}");
    });
}

/// Two bonded spheres, A clamped and B prescribed, pulled until the bond fails.
fn pull_apart(st: &mut dyn Stepper, start_gap: f64, velocity: Vec3) -> (World, icetank_core::bonds::BondBreak, f64) {
    let r = 0.01;
    let mut w = world(1e-5, Vec3::ZERO, 62e3, 0.2, 0.3);
    w.bond_parameters.shear_strength = 40e3;
    let a = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Clamped);
    let b = sphere(&mut w, Vec3::new(2.0 * r, 0.0, 0.0), r, ParticleKind::Prescribed);
    w.bonds.push(a as u32, b as u32, 2.0 * r);
    w.particles.positions[b].x += start_gap;
    w.particles.velocities[b] = velocity;
    w.params.reorder_every = 0;
    for _ in 0..10_000 {
        st.advance(&mut w, 100, &mut []).unwrap();
        if let Some(e) = w.take_breaks().pop() {
            let d = w.particles.positions[1] - w.particles.positions[0];
            return (w, e, d.length());
        }
    }
    panic!("bond never broke");
}

#[test]
fn bond_breaks_in_tension_and_in_shear_at_its_strengths() {
    each_stepper(|st| {
        let (w, e, _) = pull_apart(st, 0.0, Vec3::new(2e-3, 0.0, 0.0));
        assert_eq!(e.mode, BreakMode::Tensile);
        // The break's step: its time, and the gap then.
        let steps_after = ((w.time - e.time) / w.params.dt).round();
        let d = w.particles.positions[1].x - w.particles.positions[0].x - 2e-3 * w.params.dt * (steps_after - 1.0);
        let sigma = E * (d - 0.02) / 0.02;
        assert!((sigma / 62e3 - 1.0).abs() < 0.01, "σ at break {sigma}");
        assert!((e.normal_stress / 62e3 - 1.0).abs() < 0.01);
        assert!(!w.bonds.intact[0] && w.broken == 1 && w.bonds.intact_count == 0);
        assert_eq!(w.neighbours.contacts.len(), 1, "the broken pair joined the contact list");

        let ks = E / 0.02 / 2.6;
        let (w, e, _) = pull_apart(st, 0.0, Vec3::new(0.0, 2e-3, 0.0));
        assert_eq!(e.mode, BreakMode::Shear);
        let steps_after = ((w.time - e.time) / w.params.dt).round();
        let s = w.particles.positions[1].y - 2e-3 * w.params.dt * (steps_after - 1.0);
        assert!((ks * s / 40e3 - 1.0).abs() < 0.01, "τ at break {}", ks * s);
    });
}

#[test]
fn bonded_cantilever_deflects_as_euler_bernoulli() {
    each_stepper(|st| {
        let r = 0.005;
        let layers = 3u32;
        let (cols, rows) = (24usize, 3usize);
        let mut w = world(2e-5, Vec3::ZERO, 1e12, 0.2, 0.3);
        let s3 = 3f64.sqrt();
        let mut sites = Vec::new();
        for l in 0..layers as usize {
            for j in 0..rows {
                for i in 0..cols {
                    let b = (l % 2) as f64;
                    sites.push(Vec3::new(
                        r + 2.0 * r * i as f64 + r * (j % 2) as f64 + r * b,
                        r + s3 * r * j as f64 + b * r / s3,
                        r + 2.0 * r * icetank_core::lattice::LAYER_RATIO * l as f64,
                    ));
                }
            }
        }
        add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, layers, RHO, 0.0, Vec3::ZERO, 0);
        w.bond_parameters.damping_ratio = 0.05;
        w.params.background_damping = 60.0;
        w.params.reorder_every = 0;
        let x_max = w.particles.positions.iter().map(|p| p.x).fold(0.0, f64::max);
        let n = w.particles.len();
        let tip: Vec<usize> = (0..n).filter(|&i| w.particles.positions[i].x > x_max - 1.5 * r).collect();
        for i in 0..n {
            if w.particles.positions[i].x < 4.0 * r {
                w.particles.kinds[i] = ParticleKind::Clamped;
            }
        }
        let width = rows as f64 * s3 * r;
        let height = layers as f64 * 2.0 * r * icetank_core::lattice::LAYER_RATIO;
        // The beam's modulus from its own axial stretch, then its tip deflection under a
        // vertical load against F L³ / (3 E I).
        let stretch = 1.0;
        let mut pulled = w.clone();
        for &i in &tip {
            pulled.particles.external_forces[i] = Vec3::new(stretch / tip.len() as f64, 0.0, 0.0);
        }
        let x0 = pulled.particles.positions.clone();
        harness::run(st, &mut pulled, 10_000, 5000);
        let section = |lo: f64, hi: f64| {
            let idx: Vec<usize> = (0..n).filter(|&i| x0[i].x > lo && x0[i].x < hi).collect();
            idx.iter().map(|&i| pulled.particles.positions[i].x - x0[i].x).sum::<f64>() / idx.len() as f64
        };
        let (xa, xb) = (0.07, 0.17);
        let strain = (section(xb - 0.012, xb + 0.012) - section(xa - 0.012, xa + 0.012)) / (xb - xa);
        let modulus = stretch / (width * height) / strain;
        let f_tip = 0.05;
        for &i in &tip {
            w.particles.external_forces[i] = Vec3::new(0.0, 0.0, -f_tip / tip.len() as f64);
        }
        let z0: Vec<f64> = tip.iter().map(|&i| w.particles.positions[i].z).collect();
        let clamp_edge =
            (0..n).filter(|&i| w.particles.kinds[i] == ParticleKind::Clamped).map(|i| x0[i].x).fold(0.0, f64::max);
        let length = tip.iter().map(|&i| x0[i].x).sum::<f64>() / tip.len() as f64 - clamp_edge;
        harness::run(st, &mut w, 15_000, 5000);
        let deflection =
            tip.iter().zip(&z0).map(|(&i, z)| z - w.particles.positions[i].z).sum::<f64>() / tip.len() as f64;
        let expect = f_tip * length.powi(3) / (3.0 * modulus * width * height.powi(3) / 12.0);
        eprintln!("cantilever: E = {modulus:.3e} Pa, L = {length:.3} m, tip {deflection:.4e} m vs {expect:.4e} m");
        assert!((deflection / expect - 1.0).abs() < 0.10, "deflection {deflection:.4e} vs {expect:.4e}");
    });
}

#[test]
fn floating_sheet_settles_at_archimedes_draft() {
    each_stepper(|st| {
        let r = 0.01;
        let layers = 3;
        let h = thickness_of(r, layers);
        let mut w = world(4e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
        w.water = Some(Water::default());
        w.params.background_damping = 15.0;
        let sites = hcp_block(0.12, 0.12, r, layers);
        add_bonded_sites(
            &mut w.particles,
            &mut w.bonds,
            &sites,
            r,
            layers,
            920.0,
            0.0,
            Vec3::new(0.0, 0.0, -0.5 * h),
            0,
        );
        // The heave has settled to 0.02 % of the draft by then (it rings for 12,500 steps).
        harness::run(st, &mut w, 20_000, 5000);
        let draft = r - w.particles.positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let expect = 920.0 / 1035.0 * h;
        eprintln!("sheet: h = {h:.4} m, draft {draft:.5} m vs Archimedes {expect:.5} m");
        assert!((draft / expect - 1.0).abs() < 0.02, "draft {draft} vs {expect}");
        assert_eq!(w.broken, 0);
    });
}

#[test]
fn undamped_bonded_lattice_conserves_energy() {
    each_stepper(|st| {
        let r = 0.01;
        let mut w = world(1.0, Vec3::ZERO, 1e12, 0.2, 0.3);
        let sites = hcp_cells(3, 2, r, 3);
        add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, 3, RHO, 0.0, Vec3::ZERO, 0);
        w.params.dt = 0.05 * w.critical_time_step();
        for i in 0..w.particles.len() {
            let s = (i as f64 * 1.7).sin();
            let c = (i as f64 * 0.9).cos();
            w.particles.velocities[i] = Vec3::new(s, c, s * c) * 1e-3;
            w.particles.angular_velocities[i] = Vec3::new(c, s, -c) * 0.05;
        }
        w.prepare();
        let e0 = w.lattice_energy();
        let mean_energy = |st: &mut dyn Stepper, w: &mut World| {
            let mut sum = 0.0;
            for _ in 0..200 {
                st.advance(w, 5, &mut []).unwrap();
                sum += w.lattice_energy();
            }
            sum / 200.0
        };
        let first = mean_energy(st, &mut w);
        harness::run(st, &mut w, 40_000, 10_000);
        let last = mean_energy(st, &mut w);
        let drift = (last - first).abs() / e0;
        eprintln!("energy drift over 42,000 steps: {drift:.3e} (E0 = {e0:.4e} J)");
        assert!(drift < 1e-4, "drift {drift}");
    });
}

/// A flat square grid of n × n cells of size h, two triangles each, at z = 0 (an open surface).
fn grid_mesh(n: usize, h: f64) -> icetank_core::structures::mesh::TriMesh {
    let mut v = Vec::new();
    let half = n as f64 * h / 2.0;
    for j in 0..=n {
        for i in 0..=n {
            v.push(Vec3::new(i as f64 * h - half, j as f64 * h - half, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut t = Vec::new();
    for j in 0..n {
        for i in 0..n {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    icetank_core::structures::mesh::TriMesh::from_indexed(v, t).0
}

#[test]
fn sphere_on_a_mesh_face_edge_and_vertex_carries_exactly_its_weight() {
    use icetank_core::structures::{Motion, Structure};
    each_stepper(|st| {
        // Cell corners at multiples of 0.05 m: a face point, a shared edge, a vertex where six
        // triangles meet.
        for (name, at) in
            [("face", Vec3::new(0.0166, 0.0333, 0.0)), ("edge", Vec3::new(0.025, 0.0, 0.0)), ("vertex", Vec3::ZERO)]
        {
            let r = 0.01;
            let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
            w.params.background_damping = 30.0;
            w.structures.push(Structure::new("floor", grid_mesh(8, 0.05), Vec3::ZERO, Motion::Fixed, 0.15));
            sphere(&mut w, at + Vec3::new(0.0, 0.0, r), r, ParticleKind::Free);
            // Contact damping (e = 0.3) settles it within 400 steps, to the last bits of the weight.
            harness::run(st, &mut w, 2_000, 1_000);
            let weight = w.particles.masses[0] * 9.81;
            let s = &w.structures[0];
            let load = -s.load.force.z;
            assert_eq!(s.outputs.iter().filter(|o| o.in_contact).count(), 1, "{name}: one sphere in contact");
            assert!((load / weight - 1.0).abs() < 1e-9, "{name}: carries {load} N for a weight of {weight} N");
        }
    });
}

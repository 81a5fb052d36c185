//! The engine against closed-form physics (issue: the bonded-sphere DEM engine).

mod common;

use common::*;
use icetank_core::bonds::BreakMode;
use icetank_core::kernel::Kernel;
use icetank_core::lattice::{add_bonded_sites, hcp_block, hcp_cells, thickness_of};
use icetank_core::particles::ParticleKind;
use icetank_core::water::{Water, submerged_fraction};
use icetank_core::{Plane, Vec3};

#[test]
fn head_on_collision_restitution_matches_configured_e() {
    for e in [0.3, 0.6, 0.9] {
        let r = 0.01;
        let mut w = world(1e-6, Vec3::ZERO, 1e9, 0.2, e);
        let a = sphere(&mut w, Vec3::new(-0.011, 0.0, 0.0), r, ParticleKind::Free);
        let b = sphere(&mut w, Vec3::new(0.011, 0.0, 0.0), r, ParticleKind::Free);
        let v0 = 0.5;
        w.particles.velocities[a] = Vec3::new(v0, 0.0, 0.0);
        w.particles.velocities[b] = Vec3::new(-v0, 0.0, 0.0);
        w.run_steps(20_000).unwrap();
        let (a, b) = (w.slot_of_label(0).unwrap(), w.slot_of_label(1).unwrap());
        let dist = w.particles.positions[a].distance(w.particles.positions[b]);
        assert!(dist > 2.0 * r, "spheres separated");
        let v_rel = w.particles.velocities[b].x - w.particles.velocities[a].x;
        let measured = v_rel / (2.0 * v0);
        assert!((measured / e - 1.0).abs() < 0.02, "e = {e}: measured {measured}");
        // Momentum is conserved exactly by the pair law.
        let p = w.particles.velocities[a].x + w.particles.velocities[b].x;
        assert!(p.abs() < 1e-12);
    }
}

/// Three bonded spheres (a rigid triangle: it cannot roll) on a plane, gravity tilted by θ.
fn slide_on_incline(theta_deg: f64, mu: f64) -> (f64, f64) {
    let r = 0.01;
    let th = theta_deg.to_radians();
    let g = 9.81;
    let mut w = world(2e-6, Vec3::new(g * th.sin(), 0.0, -g * th.cos()), 1e12, 0.2, 0.3);
    w.planes.push(Plane { point: Vec3::ZERO, normal: Vec3::Z, friction: mu });
    bonded_triangle(&mut w, r);
    sliding_acceleration(&mut w)
}

#[test]
fn block_on_incline_sticks_below_friction_angle_and_slides_above() {
    let mu: f64 = 0.3;
    let critical = mu.atan().to_degrees();
    let (_, v) = slide_on_incline(critical - 3.0, mu);
    assert!(v.abs() < 1e-4, "sticks below atan μ: v = {v}");
    for theta in [critical + 5.0, critical + 15.0] {
        let (a, _) = slide_on_incline(theta, mu);
        let th = theta.to_radians();
        let expect = 9.81 * (th.sin() - mu * th.cos());
        assert!((a / expect - 1.0).abs() < 0.02, "θ = {theta}: a = {a}, expected {expect}");
    }
}

/// Two bonded spheres: A clamped, B prescribed. Returns the world after the break and the
/// break event.
fn pull_apart(
    start_gap: f64,
    velocity: Vec3,
    kernel: Kernel,
) -> (icetank_core::World, icetank_core::bonds::BondBreak, f64) {
    let r = 0.01;
    let strength = 62e3;
    let mut w = world(1e-5, Vec3::ZERO, strength, 0.2, 0.3);
    w.set_kernel(kernel).unwrap();
    w.bond_parameters.shear_strength = 40e3;
    let a = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Clamped);
    let b = sphere(&mut w, Vec3::new(2.0 * r, 0.0, 0.0), r, ParticleKind::Prescribed);
    w.bonds.push(a as u32, b as u32, 2.0 * r);
    w.particles.positions[b].x += start_gap;
    w.particles.velocities[b] = velocity;
    w.params.reorder_every = 0;
    for _ in 0..1_000_000 {
        w.step().unwrap();
        if let Some(e) = w.take_breaks().pop() {
            let d = w.particles.positions[1] - w.particles.positions[0];
            return (w, e, d.length());
        }
    }
    panic!("bond never broke");
}

#[test]
fn bond_breaks_in_tension_at_its_normal_strength() {
    for kernel in Kernel::available() {
        tension_break(kernel);
    }
}

fn tension_break(kernel: Kernel) {
    let (w, e, _) = pull_apart(0.0, Vec3::new(2e-3, 0.0, 0.0), kernel);
    assert_eq!(e.mode, BreakMode::Tensile);
    // σ from the kinematics at the failing step: E_p (d − d₀) / d₀ (positions of that step).
    let d = w.particles.positions[1].x - w.particles.positions[0].x - 2e-3 * w.params.dt;
    let sigma = E * (d - 0.02) / 0.02;
    assert!((sigma / 62e3 - 1.0).abs() < 0.01, "σ at break {sigma}");
    assert!((e.normal_stress / 62e3 - 1.0).abs() < 0.01);
    assert!(!w.bonds.intact[0] && w.broken == 1);
}

#[test]
fn bond_breaks_in_shear_at_its_shear_strength_raised_by_compression() {
    for kernel in Kernel::available() {
        shear_break(kernel);
    }
}

fn shear_break(kernel: Kernel) {
    let ks = E / 0.02 / 2.6;
    // Pure shear.
    let (w, e, _) = pull_apart(0.0, Vec3::new(0.0, 2e-3, 0.0), kernel);
    assert_eq!(e.mode, BreakMode::Shear);
    let s = w.particles.positions[1].y - 2e-3 * w.params.dt;
    let tau = ks * s;
    assert!((tau / 40e3 - 1.0).abs() < 0.01, "τ at break {tau}");
    let s_free = s;
    // Under compression σ_c: τ^s = σ_b^s + μ_b σ_c.
    let squeeze = 20e3 * 0.02 / E;
    let (w, e, dist) = pull_apart(-squeeze, Vec3::new(0.0, 2e-3, 0.0), kernel);
    assert_eq!(e.mode, BreakMode::Shear);
    let s = w.particles.positions[1].y - 2e-3 * w.params.dt;
    let sigma_c = E * (0.02 - dist) / 0.02;
    let expect = 40e3 + 0.2 * sigma_c;
    assert!(sigma_c > 15e3);
    assert!((ks * s / expect - 1.0).abs() < 0.01, "τ {} vs {expect}", ks * s);
    assert!(s > s_free * 1.05, "compression strengthens the bond");
}

#[test]
fn bonded_cantilever_deflects_as_euler_bernoulli() {
    let deflections: Vec<u64> = Kernel::available().into_iter().map(|k| cantilever(k).to_bits()).collect();
    assert!(deflections.iter().all(|&d| d == deflections[0]), "the kernels disagree: {deflections:?}");
}

/// The tip deflection of the bonded cantilever with one kernel of the bond pass, m.
fn cantilever(kernel: Kernel) -> f64 {
    let r = 0.005;
    let layers = 5u32;
    let (cols, rows) = (30usize, 4usize);
    let beam = |load: Vec3| -> (icetank_core::World, Vec<usize>) {
        let mut w = world(2e-5, Vec3::ZERO, 1e12, 0.2, 0.3);
        w.set_kernel(kernel).unwrap();
        let mut sites = Vec::new();
        for l in 0..layers as usize {
            for j in 0..rows {
                for i in 0..cols {
                    let b = (l % 2) as f64;
                    let s3 = 3f64.sqrt();
                    sites.push(Vec3::new(
                        r + 2.0 * r * i as f64 + r * (j % 2) as f64 + r * b,
                        r + s3 * r * j as f64 + b * r / s3,
                        r + 2.0 * r * icetank_core::lattice::LAYER_RATIO * l as f64,
                    ));
                }
            }
        }
        let mut p = std::mem::take(&mut w.particles);
        let mut b = std::mem::take(&mut w.bonds);
        add_bonded_sites(&mut p, &mut b, &sites, r, layers, RHO, 0.0, Vec3::ZERO, 0);
        w.particles = p;
        w.bonds = b;
        w.bond_parameters.damping_ratio = 0.05;
        w.params.background_damping = 60.0;
        let x_max = w.particles.positions.iter().map(|p| p.x).fold(0.0, f64::max);
        let mut tip = Vec::new();
        for i in 0..w.particles.len() {
            let x = w.particles.positions[i].x;
            if x < 4.0 * r {
                w.particles.kinds[i] = ParticleKind::Clamped;
            }
            if x > x_max - 1.5 * r {
                tip.push(i);
            }
        }
        for &i in &tip {
            w.particles.external_forces[i] = load / tip.len() as f64;
        }
        w.params.reorder_every = 0;
        (w, tip)
    };
    let width = rows as f64 * 3f64.sqrt() * r;
    let height = layers as f64 * 2.0 * r * icetank_core::lattice::LAYER_RATIO;
    let area = width * height;
    // Axial stretch: strain between two interior sections.
    let f_axial = 2.0;
    let (mut w, _) = beam(Vec3::new(f_axial, 0.0, 0.0));
    let x0: Vec<Vec3> = w.particles.positions.clone();
    w.run_steps(10_000).unwrap();
    let section = |x_lo: f64, x_hi: f64| -> f64 {
        let idx: Vec<usize> = (0..x0.len()).filter(|&i| x0[i].x > x_lo && x0[i].x < x_hi).collect();
        idx.iter().map(|&i| w.particles.positions[i].x - x0[i].x).sum::<f64>() / idx.len() as f64
    };
    let (xa, xb) = (0.09, 0.21);
    let strain = (section(xb - 0.012, xb + 0.012) - section(xa - 0.012, xa + 0.012)) / (xb - xa);
    let modulus = f_axial / area / strain;
    assert!(modulus > 0.3 * E && modulus < 3.0 * E, "effective modulus {modulus:.4e} vs E_p {E:.4e}");

    // Tip load in z.
    let f_tip = 0.2;
    let (mut w, tip) = beam(Vec3::new(0.0, 0.0, -f_tip));
    let z0: Vec<f64> = tip.iter().map(|&i| w.particles.positions[i].z).collect();
    let clamp_edge = w
        .particles
        .positions
        .iter()
        .zip(&w.particles.kinds)
        .filter(|(_, k)| **k == ParticleKind::Clamped)
        .map(|(p, _)| p.x)
        .fold(0.0, f64::max);
    let tip_x = tip.iter().map(|&i| w.particles.positions[i].x).sum::<f64>() / tip.len() as f64;
    let length = tip_x - clamp_edge;
    w.run_steps(15_000).unwrap();
    let deflection = tip.iter().zip(&z0).map(|(&i, z)| z - w.particles.positions[i].z).sum::<f64>() / tip.len() as f64;
    let inertia = width * height.powi(3) / 12.0;
    let expect = f_tip * length.powi(3) / (3.0 * modulus * inertia);
    eprintln!(
        "cantilever ({kernel} kernel): E_p = {E:.3e} Pa, effective E from axial stretch = {modulus:.3e} Pa, \
         L = {length:.4} m, tip deflection {deflection:.4e} m vs Euler–Bernoulli {expect:.4e} m"
    );
    assert!((deflection / expect - 1.0).abs() < 0.10, "{kernel}: deflection {deflection:.4e} vs {expect:.4e}");
    deflection
}

#[test]
fn floating_sphere_settles_at_archimedes_draft() {
    let r = 0.01;
    let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
    w.water = Some(Water::default());
    w.params.background_damping = 20.0;
    sphere(&mut w, Vec3::new(0.0, 0.0, 0.02), r, ParticleKind::Free);
    w.run_steps(100_000).unwrap();
    let s = r - w.particles.positions[0].z;
    // f(s) = ρ / ρ_w, solved by bisection.
    let target = RHO / 1035.0;
    let (mut lo, mut hi) = (0.0, 2.0 * r);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if submerged_fraction(mid, r) < target { lo = mid } else { hi = mid }
    }
    assert!((s / lo - 1.0).abs() < 0.02, "draft {s} vs {lo}");
    assert!((s / lo - 1.0).abs() < 1e-3, "draft {s} vs {lo}");
}

#[test]
fn floating_sheet_settles_at_archimedes_draft() {
    for kernel in Kernel::available() {
        floating_sheet(kernel);
    }
}

fn floating_sheet(kernel: Kernel) {
    let r = 0.01;
    let layers = 5;
    let h = thickness_of(r, layers);
    let mut w = world(4e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
    w.set_kernel(kernel).unwrap();
    w.water = Some(Water::default());
    w.params.background_damping = 15.0;
    let sites = hcp_block(0.2, 0.2, r, layers);
    let mut p = std::mem::take(&mut w.particles);
    let mut b = std::mem::take(&mut w.bonds);
    add_bonded_sites(&mut p, &mut b, &sites, r, layers, 920.0, 0.0, Vec3::new(0.0, 0.0, -0.5 * h), 0);
    w.particles = p;
    w.bonds = b;
    w.run_steps(25_000).unwrap();
    let bottom = w.particles.positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min) - r;
    let draft = -bottom;
    let expect = 920.0 / 1035.0 * h;
    eprintln!("sheet ({kernel} kernel): h = {h:.4} m, draft {draft:.5} m vs Archimedes {expect:.5} m");
    assert!((draft / expect - 1.0).abs() < 0.02, "draft {draft} vs {expect}");
    assert_eq!(w.broken, 0);
}

#[test]
fn undamped_bonded_lattice_conserves_energy() {
    for kernel in Kernel::available() {
        energy_drift(kernel);
    }
}

fn energy_drift(kernel: Kernel) {
    let r = 0.01;
    let mut w = world(1.0, Vec3::ZERO, 1e12, 0.2, 0.3);
    w.set_kernel(kernel).unwrap();
    let sites = hcp_cells(3, 2, r, 3);
    let mut p = std::mem::take(&mut w.particles);
    let mut b = std::mem::take(&mut w.bonds);
    add_bonded_sites(&mut p, &mut b, &sites, r, 3, RHO, 0.0, Vec3::ZERO, 0);
    w.particles = p;
    w.bonds = b;
    w.params.dt = 0.05 * w.critical_time_step();
    // A small, arbitrary velocity field (deterministic).
    for i in 0..w.particles.len() {
        let s = (i as f64 * 1.7).sin();
        let c = (i as f64 * 0.9).cos();
        w.particles.velocities[i] = Vec3::new(s, c, s * c) * 1e-3;
        w.particles.angular_velocities[i] = Vec3::new(c, s, -c) * 0.05;
    }
    w.prepare();
    let mean_energy = |w: &mut icetank_core::World, steps: usize| {
        let mut sum = 0.0;
        for _ in 0..steps {
            w.step().unwrap();
            sum += w.lattice_energy();
        }
        sum / steps as f64
    };
    let e0 = w.lattice_energy();
    let first = mean_energy(&mut w, 2_000);
    w.run_steps(96_000).unwrap();
    let last = mean_energy(&mut w, 2_000);
    let drift = (last - first).abs() / e0;
    eprintln!("energy drift over 1e5 steps ({kernel} kernel): {drift:.3e} (E0 = {e0:.4e} J)");
    assert!(drift < 1e-4, "drift {drift}");
    assert_eq!(w.broken, 0);
}

/// A free sphere between a clamped one and a prescribed one that closes in at speed v, all
/// elements crushing at σ_cr.
fn squeeze(sigma: f64, bonded: bool) -> icetank_core::World {
    let r = 0.01;
    let mut w = world(1e-5, Vec3::ZERO, 62e3, 0.2, 0.3);
    w.material.crushing_strength = Some(sigma);
    let c = sphere(&mut w, Vec3::ZERO, r, ParticleKind::Clamped);
    let f = sphere(&mut w, Vec3::new(2.0 * r, 0.0, 0.0), r, ParticleKind::Free);
    let p = sphere(&mut w, Vec3::new(4.0 * r, 0.0, 0.0), r, ParticleKind::Prescribed);
    if bonded {
        w.bonds.push(c as u32, f as u32, 2.0 * r);
        w.bonds.push(f as u32, p as u32, 2.0 * r);
    }
    w.particles.velocities[p] = Vec3::new(-0.05, 0.0, 0.0);
    w.params.reorder_every = 0;
    w
}

#[test]
fn a_bond_pressed_past_the_crushing_strength_fails_in_crushing_and_its_contact_holds_the_crushing_force() {
    let (r, sigma) = (0.01, 30e3);
    let mut w = squeeze(sigma, true);
    let area = std::f64::consts::PI * r * r;
    let mut first = None;
    for _ in 0..4000 {
        w.step().unwrap();
        if let Some(e) = w.take_breaks().into_iter().next() {
            first.get_or_insert(e);
        }
        // Whatever the overlap, the clamped element never feels more than σ_cr A (+ the
        // dashpot of a slow approach).
        let push = -w.particles.forces[0].x;
        assert!(push < sigma * area * 1.02, "{push} N against {} N", sigma * area);
    }
    let e = first.expect("the bond crushed");
    assert_eq!(e.mode, BreakMode::Crushing);
    // At failure the mean compressive stress was σ_cr: with both bonds equally pressed, each
    // bond is shortened by σ_cr d₀ / E.
    assert!(w.neighbours.contacts.crushed.iter().any(|&d| d > 0.0), "the contacts crushed on");
}

#[test]
fn an_element_crushed_to_half_its_radius_leaves_the_ice_and_the_budget_closes() {
    let sigma = 30e3;
    let mut w = squeeze(sigma, false);
    w.prepare();
    let start = w.energy_state();
    let ledger = w.energy;
    let mut crushed_at = None;
    // Closing at 0.05 m/s, the two contacts crush the free element by r/2 after about
    // 2 (r/2) / 0.05 m/s = 0.2 s.
    for step in 0..30_000 {
        w.step().unwrap();
        if crushed_at.is_none() && w.particles.kinds[1] == ParticleKind::Crushed {
            crushed_at = Some(step);
        }
    }
    let at = crushed_at.expect("the free element was crushed away") as f64 * w.params.dt;
    assert!((at / 0.2 - 1.0).abs() < 0.05, "crushed away at {at} s");
    assert_eq!(w.crushed_away().0, 1);
    // Gone: no force on it and none from it, at rest where it was.
    assert_eq!(w.particles.velocities[1], Vec3::ZERO);
    assert_eq!(w.particles.forces[0], Vec3::ZERO, "the clamped element no longer feels it");
    let b = icetank_core::energy::EnergyBalance::new(ledger, start, w.energy, w.energy_state());
    assert!(b.ledger.work > 0.0 && b.ledger.crushing > 0.9 * b.ledger.work);
    assert!(b.residual().abs() < 0.01 * b.ledger.work, "residual {} of {} J", b.residual(), b.ledger.work);
}

#[test]
fn a_structure_never_feels_more_than_the_crushing_force_of_an_element_and_crushes_it_away() {
    use icetank_core::structures::{Motion, Structure, shapes};
    let (r, sigma, v) = (0.01, 30e3, 0.05);
    let mut w = world(1e-5, Vec3::ZERO, 62e3, 0.2, 0.3);
    w.material.crushing_strength = Some(sigma);
    // A fixed block whose face is the plane x = 0; a free element against it, pressed by a
    // prescribed one closing at v.
    let block = shapes::cuboid(Vec3::ZERO, Vec3::new(0.05, 0.05, 0.05));
    w.structures.push(Structure::new("wall", block, Vec3::new(-0.05, 0.0, 0.0), Motion::Fixed, 0.0));
    let f = sphere(&mut w, Vec3::new(r, 0.0, 0.0), r, ParticleKind::Free);
    let p = sphere(&mut w, Vec3::new(3.0 * r, 0.0, 0.0), r, ParticleKind::Prescribed);
    w.particles.velocities[p] = Vec3::new(-v, 0.0, 0.0);
    w.params.reorder_every = 0;
    w.prepare();
    let (start, ledger) = (w.energy_state(), w.energy);
    let cap = sigma * std::f64::consts::PI * r * r;
    let mut crushed_at = None;
    for step in 0..25_000 {
        w.step().unwrap();
        let load = w.structures[0].load.force.length();
        assert!(load <= cap * (1.0 + 1e-9), "structure load {load} N above σ_cr π R² = {cap} N");
        if crushed_at.is_none() && w.particles.kinds[f] == ParticleKind::Crushed {
            crushed_at = Some(step as f64 * w.params.dt);
        }
    }
    // The element's crushed depth (all of the structure contact's, half of the element
    // contact's) reaches R/2 after the pair has closed by between R/2 and R.
    let at = crushed_at.expect("crushed away at the structure");
    assert!(at > 0.5 * r / v * 0.95 && at < r / v * 1.05, "crushed away at {at} s");
    assert_eq!(w.structures[0].load.contacts, 0, "the structure no longer touches it");
    let b = icetank_core::energy::EnergyBalance::new(ledger, start, w.energy, w.energy_state());
    assert!(b.residual().abs() < 0.01 * b.ledger.work, "residual {} of {} J", b.residual(), b.ledger.work);
}

#![allow(dead_code)]
//! Helpers shared by the physics tests.

use icetank_core::bonds::BondParameters;
use icetank_core::particles::{ParticleKind, ParticleSpec};
use icetank_core::{ContactMaterial, Vec3, World, WorldParameters};

pub const E: f64 = 7.5e6;
pub const RHO: f64 = 900.0;

pub fn bond_params(strength: f64) -> BondParameters {
    BondParameters {
        modulus: E,
        poisson: 0.3,
        normal_strength: strength,
        shear_strength: strength,
        friction: 0.2,
        radius_multiplier: 1.0,
        damping_ratio: 0.0,
    }
}

pub fn material(friction: f64, restitution: f64) -> ContactMaterial {
    ContactMaterial { modulus: E, poisson: 0.3, friction, restitution, crushing_strength: None }
}

pub fn world(dt: f64, gravity: Vec3, strength: f64, friction: f64, restitution: f64) -> World {
    let params = WorldParameters { dt, gravity, ..Default::default() };
    World::new(params, bond_params(strength), material(friction, restitution))
}

pub fn sphere(w: &mut World, at: Vec3, r: f64, kind: ParticleKind) -> usize {
    let volume = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    w.particles.push(ParticleSpec { position: at, radius: r, volume, density: RHO, kind, floe: 0 })
}

/// Three bonded spheres of radius r (a rigid triangle: it cannot roll) resting on z = 0.
pub fn bonded_triangle(w: &mut World, r: f64) {
    let s3 = 3f64.sqrt();
    for p in [Vec3::new(0.0, 0.0, r), Vec3::new(2.0 * r, 0.0, r), Vec3::new(r, s3 * r, r)] {
        sphere(w, p, r, ParticleKind::Free);
    }
    w.bonds.push(0, 1, 2.0 * r);
    w.bonds.push(1, 2, 2.0 * r);
    w.bonds.push(0, 2, 2.0 * r);
    w.bond_parameters.damping_ratio = 0.2;
}

/// Mean x velocity after 50,000 steps and the acceleration over the next 50,000.
pub fn sliding_acceleration(w: &mut World) -> (f64, f64) {
    let mean_vx = |w: &World| w.particles.velocities.iter().map(|v| v.x).sum::<f64>() / w.particles.len() as f64;
    w.run_steps(50_000).unwrap();
    let (t1, v1) = (w.time, mean_vx(w));
    w.run_steps(50_000).unwrap();
    ((mean_vx(w) - v1) / (w.time - t1), mean_vx(w))
}

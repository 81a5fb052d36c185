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
    ContactMaterial { modulus: E, poisson: 0.3, friction, restitution }
}

pub fn world(dt: f64, gravity: Vec3, strength: f64, friction: f64, restitution: f64) -> World {
    let params = WorldParameters { dt, gravity, ..Default::default() };
    World::new(params, bond_params(strength), material(friction, restitution))
}

pub fn sphere(w: &mut World, at: Vec3, r: f64, kind: ParticleKind) -> usize {
    let volume = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    w.particles.push(ParticleSpec { position: at, radius: r, volume, density: RHO, kind, floe: 0 })
}

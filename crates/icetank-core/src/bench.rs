//! The standard bonded problem of the benchmarks (one definition for `icetank bench`, the
//! criterion benches and the LAMMPS comparison deck).
//!
//! An HCP sheet of equal spheres, R = 5 mm, 5 layers, nx × ny cells (N = 10·nx·ny),
//! ρ = 920 kg/m³, E_p = 7.5 MPa, ν = 0.3, every touching pair bonded (σ_b = 30 kPa), contacts
//! with μ = 0.3, gravity, resting on a floor plane (no water), far end and both sides clamped
//! over 1.5 lattice spacings, a rigid vertical cylinder of radius 0.05 m pushed into the free
//! edge at 0.1 m/s, Δt = 1e-5 s.

use crate::bonds::BondParameters;
use crate::lattice::{add_bonded_sites, hcp_cells};
use crate::particles::ParticleKind;
use crate::structures::{Motion, Structure, shapes};
use crate::{ContactMaterial, Plane, Vec3, World, WorldParameters};

pub const RADIUS: f64 = 0.005;
pub const LAYERS: u32 = 5;

/// Cells for about `n` elements, with the 59 : 34 aspect of the reference sizes.
pub fn cells_for(n: usize) -> (usize, usize) {
    let ny = ((n as f64 / (10.0 * 59.0 / 34.0)).sqrt()).round().max(1.0) as usize;
    let nx = ((n as f64 / (10.0 * ny as f64)).round()).max(1.0) as usize;
    (nx, ny)
}

pub fn standard_problem(nx: usize, ny: usize) -> World {
    let r = RADIUS;
    let bonds = BondParameters {
        modulus: 7.5e6,
        poisson: 0.3,
        normal_strength: 30e3,
        shear_strength: 30e3,
        friction: 0.3,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    };
    let material =
        ContactMaterial { modulus: 7.5e6, poisson: 0.3, friction: 0.3, restitution: 0.5, crushing_strength: None };
    let params = WorldParameters { dt: 1e-5, skin: 0.2 * r, ..Default::default() };
    let mut w = World::new(params, bonds, material);
    let sites = hcp_cells(nx, ny, r, LAYERS);
    add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, LAYERS, 920.0, 0.0, Vec3::ZERO, 0);
    w.planes.push(Plane { point: Vec3::ZERO, normal: Vec3::Z, friction: 0.3 });
    let (lo, hi) = w
        .particles
        .positions
        .iter()
        .fold((Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY)), |(a, b), p| (a.min(*p), b.max(*p)));
    let band = 1.5 * 2.0 * r;
    for i in 0..w.particles.len() {
        let p = w.particles.positions[i];
        if p.x > hi.x - band || p.y < lo.y + band || p.y > hi.y - band {
            w.particles.kinds[i] = ParticleKind::Clamped;
        }
    }
    let cylinder = shapes::cylinder(0.1, -0.05, 0.1, 48);
    let start = Vec3::new(lo.x - r - 0.05 - 1e-3, 0.5 * (lo.y + hi.y), 0.0);
    let motion = Motion::Tow { velocity: Vec3::new(0.1, 0.0, 0.0), start: 0.0, ramp: 0.0 };
    w.structures.push(Structure::new("cylinder", cylinder, start, motion, 0.3));
    w
}

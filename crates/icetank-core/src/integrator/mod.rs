//! Velocity Verlet and the critical time step (SPEC §2.7).

use crate::bonds::BondParameters;
use crate::contact::{sphere_sphere_stiffness, sphere_wall_stiffness};
use crate::math::Real;
use crate::particles::Particles;

/// Critical time-step estimate √(m_min / k_max), s, with k_max the stiffest of bonds,
/// sphere–sphere contacts and walls (k_w = π E R). The default step is α times this.
pub fn critical_time_step(
    particles: &Particles,
    bonds: &crate::bonds::Bonds,
    bond: &BondParameters,
    contact_modulus: Real,
) -> Real {
    let mut m_min = f64::INFINITY;
    let mut k_max: Real = 0.0;
    for i in 0..particles.len() {
        m_min = m_min.min(particles.masses[i]);
        let r = particles.radii[i];
        k_max =
            k_max.max(sphere_wall_stiffness(contact_modulus, r)).max(sphere_sphere_stiffness(contact_modulus, r, r));
    }
    for k in 0..bonds.len() {
        let (a, b) = (bonds.a[k] as usize, bonds.b[k] as usize);
        k_max = k_max.max(bond.normal_stiffness(particles.radii[a], particles.radii[b], bonds.rest_lengths[k]));
    }
    if k_max == 0.0 || !m_min.is_finite() {
        return f64::INFINITY;
    }
    (m_min / k_max).sqrt()
}

/// Default safety factor α of Δt = α √(m_min / k_max).
pub const DEFAULT_TIME_STEP_FACTOR: Real = 0.2;

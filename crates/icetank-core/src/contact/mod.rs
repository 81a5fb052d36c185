//! Contacts: geometry (one pure function per shape pair) and the one contact law that serves
//! sphere–sphere, sphere–plane and sphere–triangle contacts alike (SPEC §2.3, §2.5).

pub mod geometry;

use crate::math::{Real, Vec3, project_keep_length};
use serde::{Deserialize, Serialize};

/// Linear spring–dashpot normal force with an incremental Coulomb-capped tangential spring;
/// with a crushing force, elastic–perfectly plastic in the normal direction (the ice crushes at
/// its compressive strength, physics.md "Crushing").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    /// Normal stiffness k_n, N/m.
    pub normal_stiffness: Real,
    /// Tangential stiffness k_s, N/m.
    pub tangential_stiffness: Real,
    /// Normal damping ratio ζ (from the restitution coefficient, [`damping_ratio_for_restitution`]).
    pub damping_ratio: Real,
    /// Coulomb friction coefficient μ.
    pub friction: Real,
    /// Largest elastic normal force F_y = σ_cr A, N: beyond it the overlap grows as crushed
    /// depth, not as spring. Infinite for an elastic contact.
    pub crushing_force: Real,
}

/// State of one contact as the law sees it.
#[derive(Clone, Copy, Debug)]
pub struct ContactInput {
    /// Overlap δ > 0, m.
    pub overlap: Real,
    /// Unit normal pointing from the other body to this particle.
    pub normal: Vec3,
    /// Velocity of this particle's surface at the contact point minus the other body's, m/s.
    pub relative_velocity: Vec3,
    /// Stored tangential force of the previous step, N.
    pub spring: Vec3,
    /// Effective mass m* of the pair (m for a rigid wall), kg.
    pub effective_mass: Real,
    pub dt: Real,
    /// Crushed depth δ_p of the contact so far, m: the spring holds δ − δ_p.
    pub crushed: Real,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactOutput {
    /// Force on this particle, N.
    pub force: Vec3,
    /// Normal force magnitude, N.
    pub normal_force: Real,
    /// Tangential spring to store for the next step, N.
    pub spring: Vec3,
    /// Energy the normal dashpot took out over this step, J: (F_n − k_n δ)·δ̇·Δt ≥ 0 (it is
    /// the whole spring energy rate when the force is clamped at zero).
    pub damped: Real,
    /// Energy lost to Coulomb sliding over this step, J (0 while the contact sticks).
    pub slid: Real,
    /// Crushed depth to store for the next step, m (never less than the input's).
    pub crushed: Real,
    /// Energy taken out by crushing over this step, J: F_y times the growth of the crushed
    /// depth.
    pub crushing: Real,
}

impl ContactLaw {
    /// The law of a contact of normal stiffness k_n between bodies of Poisson ratio ν:
    /// k_s = k_n / (2(1+ν)) (SPEC §2.3).
    #[inline]
    pub fn new(normal_stiffness: Real, poisson: Real, damping_ratio: Real, friction: Real) -> Self {
        ContactLaw {
            normal_stiffness,
            tangential_stiffness: normal_stiffness / (2.0 * (1.0 + poisson)),
            damping_ratio,
            friction,
            crushing_force: Real::INFINITY,
        }
    }

    /// The same law, crushing at normal force F_y (infinite: elastic).
    #[inline]
    pub fn crushing_at(self, crushing_force: Real) -> Self {
        ContactLaw { crushing_force, ..self }
    }

    /// F_n = max(0, k_n (δ − δ_p) + c_n δ̇), at most F_y, with δ_p the crushed depth: a spring
    /// pressed past F_y/k_n crushes instead (δ_p grows, F_n = F_y, no dashpot); F_s += −k_s v_s Δt rotated into the tangent plane, capped at μ F_n (SPEC §2.3,
    /// paper eq. 9). A contact whose crushed depth exceeds its overlap is open: no force.
    #[inline]
    pub fn force(&self, c: ContactInput) -> ContactOutput {
        let vn = c.relative_velocity.dot(c.normal);
        let overlap_rate = -vn;
        let compression = c.overlap - c.crushed;
        let (elastic, normal_force, crushed, crushing) = if compression <= 0.0 {
            (0.0, 0.0, c.crushed, 0.0)
        } else {
            let trial = self.normal_stiffness * compression;
            if trial > self.crushing_force {
                // Crushing: the ice gives way at F_y whatever the rate.
                let crushed = c.overlap - self.crushing_force / self.normal_stiffness;
                (self.crushing_force, self.crushing_force, crushed, self.crushing_force * (crushed - c.crushed))
            } else {
                let damping = 2.0 * self.damping_ratio * (c.effective_mass * self.normal_stiffness).sqrt();
                let total = (trial + damping * overlap_rate).clamp(0.0, self.crushing_force);
                (trial, total, c.crushed, 0.0)
            }
        };
        let vt = c.relative_velocity - c.normal * vn;
        let before = project_keep_length(c.spring, c.normal);
        let trial = before - vt * (self.tangential_stiffness * c.dt);
        let mut spring = trial;
        let cap = self.friction * normal_force;
        let len2 = spring.length_squared();
        let mut slid = 0.0;
        if len2 > cap * cap {
            spring = if len2 > 0.0 { spring * (cap / len2.sqrt()) } else { spring };
            if self.tangential_stiffness > 0.0 {
                // The work the relative slip Δx = (F_before − F_trial)/k_s did against the
                // mean of the forces before and after (the trapezoid of the time step), less
                // the spring energy gained: C·|slip| in steady sliding, 0 while it sticks.
                let work = -(before + spring).dot(before - trial);
                let gained = spring.length_squared() - before.length_squared();
                slid = (work - gained) / (2.0 * self.tangential_stiffness);
            }
        }
        let damped = (normal_force - elastic) * overlap_rate * c.dt;
        ContactOutput { force: c.normal * normal_force + spring, normal_force, spring, damped, slid, crushed, crushing }
    }

    /// Elastic energy held by a contact of overlap δ, crushed depth δ_p and tangential spring
    /// F_s, J: ½ k_n (δ − δ_p)² + |F_s|² / 2k_s.
    #[inline]
    pub fn stored_energy(&self, overlap: Real, crushed: Real, spring: Vec3) -> Real {
        let overlap = (overlap - crushed).max(0.0);
        let tangential = if self.tangential_stiffness > 0.0 {
            0.5 * spring.length_squared() / self.tangential_stiffness
        } else {
            0.0
        };
        0.5 * self.normal_stiffness * overlap * overlap + tangential
    }
}

/// Restitution of the clamped linear spring–dashpot (F_n ≥ 0) for damping ratio 0 ≤ ζ < 1.
///
/// The contact ends when the force reaches zero, before the overlap does, at the phase
/// τ = π − atan2(2ζs, 1−2ζ²), s = √(1−ζ²); there e = −δ̇/v₀ = −e^{−ζτ/s}(cos τ − (ζ/s) sin τ).
pub fn restitution_of_damping_ratio(zeta: Real) -> Real {
    if zeta <= 0.0 {
        return 1.0;
    }
    let s = (1.0 - zeta * zeta).sqrt();
    let tau = std::f64::consts::PI - (2.0 * zeta * s).atan2(1.0 - 2.0 * zeta * zeta);
    -(-zeta * tau / s).exp() * (tau.cos() - zeta / s * tau.sin())
}

/// Largest damping ratio used (under-damped).
pub const MAX_DAMPING_RATIO: Real = 0.99;
/// Smallest restitution the clamped under-damped law reaches (at ζ = 0.99 it gives 0.137), rounded up.
pub const MIN_RESTITUTION: Real = 0.15;

/// Damping ratio that gives restitution `e` with the clamped law (choice, SPEC §2.3 note): the
/// textbook ζ = −ln e/√(π² + ln² e) assumes the contact lasts until the overlap vanishes and
/// overshoots e by a third at e = 0.3; this inverts the clamped law exactly (bisection).
pub fn damping_ratio_for_restitution(e: Real) -> Real {
    debug_assert!(e >= MIN_RESTITUTION - 1e-12, "restitution below {MIN_RESTITUTION}");
    if e >= 1.0 {
        return 0.0;
    }
    let e = e.max(1e-6);
    let (mut lo, mut hi) = (0.0, MAX_DAMPING_RATIO);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if restitution_of_damping_ratio(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Normal stiffness of two spheres of elastic modulus E: k_n = E π r_min² / (R_A + R_B)
/// (= π E R / 2 for equal spheres, the stiffness of a bond in compression).
#[inline]
pub fn sphere_sphere_stiffness(modulus: Real, ra: Real, rb: Real) -> Real {
    let rmin = ra.min(rb);
    modulus * std::f64::consts::PI * rmin * rmin / (ra + rb)
}

/// Normal stiffness of a sphere against a rigid wall or mesh: k_w = π E R (choice, SPEC §2.5).
#[inline]
pub fn sphere_wall_stiffness(modulus: Real, r: Real) -> Real {
    modulus * std::f64::consts::PI * r
}

/// Effective mass of a pair; a body of infinite mass (clamped, prescribed) gives the other's.
#[inline]
pub fn effective_mass(ma: Real, mb: Real) -> Real {
    if !ma.is_finite() {
        mb
    } else if !mb.is_finite() {
        ma
    } else {
        ma * mb / (ma + mb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restitution_inversion_round_trips() {
        assert!(restitution_of_damping_ratio(MAX_DAMPING_RATIO) < MIN_RESTITUTION);
        for e in [0.15, 0.2, 0.3, 0.5, 0.9, 0.99] {
            let z = damping_ratio_for_restitution(e);
            assert!((restitution_of_damping_ratio(z) - e).abs() < 1e-9, "e={e}");
        }
        assert!((restitution_of_damping_ratio(1e-12) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn tangential_force_never_exceeds_coulomb_cap() {
        let law = ContactLaw::new(1e5, 0.25, 0.0, 0.2);
        let out = law.force(ContactInput {
            overlap: 1e-4,
            normal: Vec3::Z,
            relative_velocity: Vec3::new(10.0, 0.0, 0.0),
            spring: Vec3::ZERO,
            effective_mass: 1.0,
            dt: 1e-3,
            crushed: 0.0,
        });
        assert!((out.spring.length() - 0.2 * 10.0).abs() < 1e-12);
        assert!(out.spring.x < 0.0, "friction opposes sliding");
    }

    #[test]
    fn sliding_loses_the_friction_work_and_sticking_loses_nothing() {
        let law = ContactLaw::new(1e5, 0.25, 0.0, 0.2);
        let (overlap, dt, v) = (1e-4, 1e-5, 0.5);
        let cap = 0.2 * 1e5 * overlap;
        let input = |spring: Vec3, speed: Real| ContactInput {
            overlap,
            normal: Vec3::Z,
            relative_velocity: Vec3::new(speed, 0.0, 0.0),
            spring,
            effective_mass: 1.0,
            dt,
            crushed: 0.0,
        };
        // Steady sliding at the cap: F·v·Δt.
        let out = law.force(input(Vec3::new(-cap, 0.0, 0.0), v));
        assert!((out.slid - cap * v * dt).abs() < 1e-9 * cap * v * dt, "{} vs {}", out.slid, cap * v * dt);
        // Below the cap the spring stores what the slip does: nothing is lost.
        let out = law.force(input(Vec3::new(-0.1 * cap, 0.0, 0.0), v));
        assert_eq!(out.slid, 0.0);
    }

    #[test]
    fn a_crushing_contact_holds_its_crushing_force_and_gives_back_only_its_spring() {
        // Pressed at constant speed far past F_y/k: the force stays at F_y, the crushed depth
        // takes the rest of the overlap, and crushing books F_y times that depth.
        let (k, fy, dt, v) = (1e5, 10.0, 1e-5, 0.1);
        let law = ContactLaw::new(k, 0.3, 0.0, 0.2).crushing_at(fy);
        let mut crushed = 0.0;
        let mut booked = 0.0;
        let steps = 2000;
        let mut last = 0.0;
        for n in 1..=steps {
            let out = law.force(ContactInput {
                overlap: v * dt * n as Real,
                normal: Vec3::Z,
                relative_velocity: Vec3::new(0.0, 0.0, -v),
                spring: Vec3::ZERO,
                effective_mass: 1.0,
                dt,
                crushed,
            });
            assert!(out.normal_force <= fy * (1.0 + 1e-12));
            assert!(out.crushed >= crushed, "crushed depth never shrinks");
            crushed = out.crushed;
            booked += out.crushing;
            last = out.normal_force;
        }
        let overlap = v * dt * steps as Real;
        assert!((last - fy).abs() < 1e-9);
        assert!((crushed - (overlap - fy / k)).abs() < 1e-15);
        // Work in = ½ F_y δ_y (spring) + F_y δ_p (crushed): the budget closes exactly.
        let work: Real = 0.5 * fy * (fy / k) + fy * crushed;
        let stored = law.stored_energy(overlap, crushed, Vec3::ZERO);
        assert!((booked + stored - work).abs() < 1e-12 * work, "{booked} + {stored} vs {work}");
        assert!((stored - 0.5 * fy * fy / k).abs() < 1e-15);
        // Released, the contact opens once the overlap falls below the crushed depth.
        let open = law.force(ContactInput {
            overlap: crushed * 0.999,
            normal: Vec3::Z,
            relative_velocity: Vec3::ZERO,
            spring: Vec3::ZERO,
            effective_mass: 1.0,
            dt,
            crushed,
        });
        assert_eq!(open.normal_force, 0.0);
        assert_eq!(open.crushed, crushed);
        // Without a crushing force the same overlap is all spring.
        let elastic = ContactLaw::new(k, 0.3, 0.0, 0.2).force(ContactInput {
            overlap,
            normal: Vec3::Z,
            relative_velocity: Vec3::ZERO,
            spring: Vec3::ZERO,
            effective_mass: 1.0,
            dt,
            crushed: 0.0,
        });
        assert!((elastic.normal_force - k * overlap).abs() < 1e-9 && elastic.crushing == 0.0);
    }
}

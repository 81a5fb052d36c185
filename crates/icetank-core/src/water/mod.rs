//! Simplified hydrodynamics (SPEC §2.6): spherical-cap buoyancy, drag and drag torque per
//! sphere; still water at z = `level`. No flow solver.

use crate::math::{GRAVITY, Real, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Water {
    /// Density ρ_w, kg/m³ (paper: 1035).
    pub density: Real,
    /// Still-water level, m.
    pub level: Real,
    /// Vertical drag coefficient C_dv.
    pub drag_vertical: Real,
    /// Horizontal drag coefficient C_dh.
    pub drag_horizontal: Real,
    /// Rotational drag coefficient C_r.
    pub drag_rotational: Real,
    /// Water velocity, m/s (still water: zero).
    pub current: Vec3,
}

impl Default for Water {
    fn default() -> Self {
        Water {
            density: 1035.0,
            level: 0.0,
            drag_vertical: 1.0,
            drag_horizontal: 0.5,
            drag_rotational: 0.1,
            current: Vec3::ZERO,
        }
    }
}

/// Submersion depth s ∈ [0, 2R] of a sphere whose centre is at height z above the level.
#[inline]
pub fn submersion(z: Real, r: Real) -> Real {
    (r - z).clamp(0.0, 2.0 * r)
}

/// Submerged volume fraction f(s) = V_cap(s) / V_sphere = s²(3R − s) / (4R³).
#[inline]
pub fn submerged_fraction(s: Real, r: Real) -> Real {
    s * s * (3.0 * r - s) / (4.0 * r * r * r)
}

/// Projected submerged areas of a sphere: (seen from below, seen from the side), m².
#[inline]
pub fn submerged_areas(s: Real, r: Real) -> (Real, Real) {
    if s <= 0.0 {
        return (0.0, 0.0);
    }
    let from_below = if s >= r { PI * r * r } else { PI * (2.0 * r * s - s * s) };
    // Circular segment of height s cut from a disc of radius R.
    let h = s.min(2.0 * r);
    let c = ((r - h) / r).clamp(-1.0, 1.0);
    let side = r * r * c.acos() - (r - h) * (2.0 * r * h - h * h).max(0.0).sqrt();
    (from_below, side)
}

/// Force and moment of the water on one element, and the rate at which its drag takes
/// energy from the element, W: −(F_drag·v + M·ω), ≥ 0 in still water (buoyancy is
/// conservative and lives in [`buoyancy_potential`]).
#[inline]
pub fn water_load(
    w: &Water,
    position: Vec3,
    velocity: Vec3,
    spin: Vec3,
    radius: Real,
    volume: Real,
) -> (Vec3, Vec3, Real) {
    let s = submersion(position.z - w.level, radius);
    if s <= 0.0 {
        return (Vec3::ZERO, Vec3::ZERO, 0.0);
    }
    let f = submerged_fraction(s, radius);
    let buoyancy = w.density * GRAVITY * volume * f;
    let (a_below, a_side) = submerged_areas(s, radius);
    let u = velocity - w.current;
    let uh = Vec3::new(u.x, u.y, 0.0);
    let drag_h = -0.5 * w.density * w.drag_horizontal * a_side * uh.length() * uh;
    let drag_v = -0.5 * w.density * w.drag_vertical * a_below * u.z.abs() * u.z;
    let drag = Vec3::new(drag_h.x, drag_h.y, drag_v);
    let torque = -0.5 * w.drag_rotational * w.density * radius.powi(5) * spin.length() * f * spin;
    (drag + Vec3::Z * buoyancy, torque, -(drag.dot(velocity) + torque.dot(spin)))
}

/// Potential energy of the buoyancy of an element whose centre is at height z above the
/// level, J, zero when it is clear of the water: U = ρ_w g V_c ∫₀^s f(s′) ds′ with
/// ∫₀^s f = (R s³ − s⁴/4) / (4R³), and ρ_w g V_c per metre below full submersion.
#[inline]
pub fn buoyancy_potential(w: &Water, z: Real, radius: Real, volume: Real) -> Real {
    let depth = radius - (z - w.level);
    if depth <= 0.0 {
        return 0.0;
    }
    let s = depth.min(2.0 * radius);
    let r3 = radius * radius * radius;
    let integral = (radius * s * s * s - 0.25 * s * s * s * s) / (4.0 * r3) + (depth - s);
    w.density * GRAVITY * volume * integral
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buoyancy_potential_is_the_integral_of_buoyancy() {
        let w = Water::default();
        let (r, v) = (0.01, 5e-6);
        for z in [0.02, 0.009, 0.0, -0.004, -0.01, -0.03] {
            let h = 1e-7;
            let force = -(buoyancy_potential(&w, z + h, r, v) - buoyancy_potential(&w, z - h, r, v)) / (2.0 * h);
            let s = submersion(z, r);
            let expect = w.density * GRAVITY * v * submerged_fraction(s, r);
            assert!((force - expect).abs() <= 1e-6 * (expect + 1e-9), "z={z}: {force} vs {expect}");
        }
    }

    #[test]
    fn cap_fraction_limits() {
        assert_eq!(submerged_fraction(0.0, 1.0), 0.0);
        assert!((submerged_fraction(1.0, 1.0) - 0.5).abs() < 1e-15);
        assert!((submerged_fraction(2.0, 1.0) - 1.0).abs() < 1e-15);
        let (b, s) = submerged_areas(2.0, 1.0);
        assert!((b - PI).abs() < 1e-12 && (s - PI).abs() < 1e-12);
        let (_, s) = submerged_areas(1.0, 1.0);
        assert!((s - PI / 2.0).abs() < 1e-12);
    }
}

//! Lindqvist (1989) level-ice resistance of a bow (paper eqs. 11–13, SPEC §2.11).

use crate::math::{GRAVITY, Real};
use serde::{Deserialize, Serialize};

/// Inputs, SI units and degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LindqvistInput {
    /// Ice thickness h, m.
    pub thickness: Real,
    /// Flexural strength σ_f, Pa.
    pub flexural_strength: Real,
    /// Ice elastic modulus E, Pa.
    pub modulus: Real,
    pub poisson: Real,
    /// Breadth B, m.
    pub breadth: Real,
    /// Stem angle φ, degrees.
    pub stem_angle_deg: Real,
    /// Waterline angle α, degrees.
    pub waterline_angle_deg: Real,
    /// Ice–hull friction μ.
    pub friction: Real,
    /// Speed v, m/s.
    pub speed: Real,
    /// Water density, kg/m³ (paper: 1035).
    pub water_density: Real,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LindqvistResult {
    /// Crushing resistance R_c, N.
    pub r_c_n: Real,
    /// Bending resistance R_b, N.
    pub r_b_n: Real,
    /// Total R_ice = (R_c + R_b)(1 + 1.4 v / √(g h)), N.
    pub r_ice_n: Real,
    /// Normal angle ψ = atan(tan φ / sin α), degrees.
    pub psi_deg: Real,
}

pub fn lindqvist(i: &LindqvistInput) -> LindqvistResult {
    let phi = i.stem_angle_deg.to_radians();
    let alpha = i.waterline_angle_deg.to_radians();
    let psi = (phi.tan() / alpha.sin()).atan();
    let (h, mu, s) = (i.thickness, i.friction, i.flexural_strength);
    let r_c = 0.5 * s * h * h * (phi.tan() + mu * phi.cos() / psi.cos()) / (1.0 - mu * phi.sin() / psi.cos());
    let stiffness = (i.modulus / (12.0 * (1.0 - i.poisson * i.poisson) * GRAVITY * i.water_density)).sqrt();
    let r_b = 27.0 / 64.0 * s * i.breadth * h.powf(1.5) / stiffness * (psi.tan() + mu * phi.cos())
        / (psi.cos() * alpha.sin())
        * (1.0 + 1.0 / psi.cos());
    let r_ice = (r_c + r_b) * (1.0 + 1.4 * i.speed / (GRAVITY * h).sqrt());
    LindqvistResult { r_c_n: r_c, r_b_n: r_b, r_ice_n: r_ice, psi_deg: psi.to_degrees() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wass(h: Real, mu: Real) -> LindqvistInput {
        LindqvistInput {
            thickness: h,
            flexural_strength: 20e3,
            modulus: 4.5e6,
            poisson: 0.3,
            breadth: 0.40,
            stem_angle_deg: 24.0,
            waterline_angle_deg: 84.0,
            friction: mu,
            speed: 0.188,
            water_density: 1035.0,
        }
    }

    #[test]
    fn worked_example_of_the_spec() {
        // The spec prints ψ to three decimals and forces to two: agree to that precision
        // (half a unit of the last digit), which is within 0.1% of each value.
        let r = lindqvist(&wass(0.03, 0.1));
        assert!((r.psi_deg - 24.117).abs() <= 0.0005, "ψ {}", r.psi_deg);
        assert!((r.r_c_n - 5.14).abs() <= 0.005, "R_c {}", r.r_c_n);
        assert!((r.r_b_n - 3.43).abs() <= 0.005, "R_b {}", r.r_b_n);
        assert!((r.r_ice_n - 12.72).abs() <= 0.005, "R_ice {}", r.r_ice_n);
    }

    #[test]
    fn frictionless_limit() {
        let r = lindqvist(&wass(0.03, 0.0));
        let phi = 24f64.to_radians();
        let psi = r.psi_deg.to_radians();
        assert!((r.r_c_n - 0.5 * 20e3 * 0.03f64.powi(2) * phi.tan()).abs() < 1e-12);
        let stiff = (4.5e6 / (12.0 * 0.91 * GRAVITY * 1035.0)).sqrt();
        let rb = 27.0 / 64.0 * 20e3 * 0.4 * 0.03f64.powf(1.5) / stiff * psi.tan()
            / (psi.cos() * 84f64.to_radians().sin())
            * (1.0 + 1.0 / psi.cos());
        assert!((r.r_b_n - rb).abs() < 1e-12);
        // Resistance grows with thickness.
        assert!(lindqvist(&wass(0.05, 0.1)).r_ice_n > lindqvist(&wass(0.02, 0.1)).r_ice_n);
    }
}

//! Froude–Cauchy scaling between model and full scale (SPEC §2.12).

use crate::math::Real;
use serde::{Deserialize, Serialize};

/// What kind of quantity is scaled, and how: model = full / λ^k.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Quantity {
    /// Lengths (and ice thickness): λ.
    Length,
    /// Strengths, stresses and elastic moduli: λ.
    Stress,
    /// Velocities: √λ.
    Velocity,
    /// Times: √λ.
    Time,
    /// Forces: λ³.
    Force,
    /// Moments: λ⁴.
    Moment,
    /// Densities, angles, friction: unscaled.
    Dimensionless,
}

impl Quantity {
    pub fn exponent(self) -> Real {
        match self {
            Quantity::Length | Quantity::Stress => 1.0,
            Quantity::Velocity | Quantity::Time => 0.5,
            Quantity::Force => 3.0,
            Quantity::Moment => 4.0,
            Quantity::Dimensionless => 0.0,
        }
    }
}

/// Full-scale value of a model-scale quantity at scale λ.
pub fn to_full(model: Real, q: Quantity, lambda: Real) -> Real {
    model * lambda.powf(q.exponent())
}

/// Model-scale value of a full-scale quantity at scale λ.
pub fn to_model(full: Real, q: Quantity, lambda: Real) -> Real {
    full / lambda.powf(q.exponent())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wass_bow_condition_at_lambda_30() {
        assert!((to_model(600e3, Quantity::Stress, 30.0) - 20e3).abs() < 1e-9);
        assert!((to_model(0.6, Quantity::Length, 30.0) - 0.02).abs() < 1e-12);
        assert!((to_model(1.5, Quantity::Length, 30.0) - 0.05).abs() < 1e-12);
        // 2 knots = 1.0289 m/s.
        assert!((to_model(2.0 * 0.514_444, Quantity::Velocity, 30.0) - 0.188).abs() < 1e-3);
        let f = 12.72;
        assert!((to_model(to_full(f, Quantity::Force, 30.0), Quantity::Force, 30.0) - f).abs() < 1e-12);
        assert!((to_full(1.0, Quantity::Force, 30.0) - 27_000.0).abs() < 1e-9);
    }
}

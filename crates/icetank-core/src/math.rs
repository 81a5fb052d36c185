//! The one place that picks the scalar and vector types.

/// Scalar type of every physical quantity (SI units).
pub type Real = f64;
/// 3-vector of [`Real`]: positions (m), velocities (m/s), forces (N), moments (N·m).
pub type Vec3 = glam::DVec3;

/// Standard gravity, m/s².
pub const GRAVITY: Real = 9.81;

/// Canonical key of an unordered pair of stable particle labels: the smaller label in the high
/// half, so sorting keys sorts pairs lexicographically.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
pub struct PairKey(pub u64);

impl PairKey {
    pub fn new(a: u32, b: u32) -> Self {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        PairKey(((lo as u64) << 32) | hi as u64)
    }
    pub fn labels(self) -> (u32, u32) {
        ((self.0 >> 32) as u32, self.0 as u32)
    }
}

/// Rotates a stored tangential vector into the plane normal to `n`, keeping its length
/// (SPEC §2.3, §2.4: stored springs follow the contact frame).
#[inline]
pub fn project_keep_length(v: Vec3, n: Vec3) -> Vec3 {
    let len2 = v.length_squared();
    if len2 == 0.0 {
        return v;
    }
    let p = v - n * v.dot(n);
    let plen2 = p.length_squared();
    if plen2 == 0.0 { Vec3::ZERO } else { p * (len2 / plen2).sqrt() }
}

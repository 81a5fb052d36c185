//! Which instruction set the vectorised passes run with, chosen at run time.
//!
//! The bond pass ([`crate::bonds::pass`]) has one source for its eight-lane update, compiled
//! three ways: for AVX-512, for AVX2, and as the scalar reference ([`crate::bonds::BondLaw::update`],
//! one bond at a time). The lanes do the reference's operations in the reference's order and
//! contract nothing into fused multiply-adds, so every kernel gives the same bits: the choice
//! changes the speed, never a result.
//!
//! The dispatch is `is_x86_feature_detected!` and `#[target_feature]` from the standard
//! library: a crate such as `multiversion` would only wrap these two.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A compiled variant of the vectorised passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// One bond at a time, the reference implementation; runs everywhere.
    Scalar,
    /// Eight lanes in two 256-bit registers (x86-64 with AVX2).
    Avx2,
    /// Eight lanes in one 512-bit register (x86-64 with AVX-512 F, DQ and VL).
    Avx512,
}

impl Kernel {
    /// Every kernel, slowest first.
    pub const ALL: [Kernel; 3] = [Kernel::Scalar, Kernel::Avx2, Kernel::Avx512];

    /// The fastest kernel this processor runs.
    pub fn detect() -> Kernel {
        Kernel::ALL.into_iter().rev().find(|k| k.is_available()).unwrap_or(Kernel::Scalar)
    }

    /// The kernels this processor runs, slowest first.
    pub fn available() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.is_available()).collect()
    }

    /// Whether this processor has the instructions the kernel is compiled for.
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }
}

/// The fastest available, so that a world read back from a checkpoint runs with what the
/// machine it resumes on has.
impl Default for Kernel {
    fn default() -> Self {
        Kernel::detect()
    }
}

impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a kernel cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KernelError {
    #[error("unknown kernel '{0}': expected scalar, avx2 or avx512")]
    Unknown(String),
    #[error("this processor cannot run the {kernel} kernel; it runs: {available}")]
    Unavailable { kernel: Kernel, available: String },
}

impl FromStr for Kernel {
    type Err = KernelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Kernel::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| KernelError::Unknown(s.to_string()))
    }
}

/// The kernel, checked against this processor.
pub fn checked(kernel: Kernel) -> Result<Kernel, KernelError> {
    if kernel.is_available() {
        Ok(kernel)
    } else {
        let available = Kernel::available().iter().map(|k| k.as_str()).collect::<Vec<_>>().join(", ");
        Err(KernelError::Unavailable { kernel, available })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scalar_kernel_always_runs_and_names_read_back() {
        assert!(Kernel::available().contains(&Kernel::Scalar));
        assert!(Kernel::detect().is_available());
        for k in Kernel::ALL {
            assert_eq!(k.as_str().parse::<Kernel>(), Ok(k));
        }
        assert!(matches!("sse9".parse::<Kernel>(), Err(KernelError::Unknown(_))));
    }
}

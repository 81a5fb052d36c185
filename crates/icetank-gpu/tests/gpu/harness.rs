//! The steppers every physics test runs on: the CPU reference, and the GPU one when an adapter
//! with 64-bit float shaders is present. Without one the GPU half is skipped with a notice,
//! unless ICETANK_REQUIRE_GPU=1 (CI sets it after installing Mesa's lavapipe), which makes a
//! missing adapter a failure.

use icetank_core::World;
use icetank_core::energy::EnergyState;
use icetank_core::stepper::{CpuStepper, Stepper};
use icetank_gpu::{Gpu, GpuStepper};

pub fn gpu() -> Option<GpuStepper> {
    match Gpu::open() {
        Ok(gpu) => Some(GpuStepper::new(gpu).expect("the kernels build")),
        Err(e) => {
            if std::env::var("ICETANK_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("ICETANK_REQUIRE_GPU=1 but: {e}");
            }
            eprintln!("GPU half skipped: {e}");
            None
        }
    }
}

/// The CPU stepper, then the GPU one when there is one.
pub fn steppers() -> Vec<Box<dyn Stepper>> {
    let mut all: Vec<Box<dyn Stepper>> = vec![Box::new(CpuStepper)];
    if let Some(g) = gpu() {
        all.push(Box::new(g));
    }
    all
}

/// Runs `steps` steps, in pieces of `every` as a recorder would. At the end the energy the
/// stepper sums (on its device, for the GPU) is the reference sum of the world it brought back.
pub fn run(stepper: &mut dyn Stepper, w: &mut World, steps: u64, every: u64) {
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        stepper.advance(w, n, &mut []).unwrap_or_else(|e| panic!("{}: {e}", stepper.backend()));
        done += n;
    }
    let held = stepper.energy_state(w).unwrap_or_else(|e| panic!("{}: {e}", stepper.backend()));
    assert_energy_close(held, w.energy_state(), stepper.backend());
}

/// Two sums of the energy held agree to rounding: each part within 1e-12 of the largest.
pub fn assert_energy_close(a: EnergyState, b: EnergyState, what: &str) {
    let parts = |e: EnergyState| [e.kinetic, e.elastic, e.potential];
    let scale = parts(b).into_iter().map(f64::abs).fold(f64::MIN_POSITIVE, f64::max);
    for ((name, x), y) in ["kinetic", "elastic", "potential"].into_iter().zip(parts(a)).zip(parts(b)) {
        assert!((x - y).abs() <= 1e-12 * scale, "{what} {name} energy: {x:e} J against {y:e} J");
    }
}

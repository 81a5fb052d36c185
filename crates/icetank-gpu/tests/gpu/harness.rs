//! The steppers every physics test runs on: the CPU reference, and the GPU one when an adapter
//! with 64-bit float shaders is present. Without one the GPU half is skipped with a notice,
//! unless ICETANK_REQUIRE_GPU=1 (CI sets it after installing Mesa's lavapipe), which makes a
//! missing adapter a failure.

use icetank_core::World;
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

/// Runs `steps` steps, in pieces of `every` as a recorder would.
pub fn run(stepper: &mut dyn Stepper, w: &mut World, steps: u64, every: u64) {
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        stepper.advance(w, n, &mut []).unwrap_or_else(|e| panic!("{}: {e}", stepper.backend()));
        done += n;
    }
}

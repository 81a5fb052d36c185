//! The steppers every physics test runs on: the CPU reference, and the GPU one when an adapter
//! with 64-bit float shaders is present. Without one the GPU half is skipped with a notice,
//! unless ICETANK_REQUIRE_GPU=1 (CI sets it after installing Mesa's lavapipe), which makes a
//! missing adapter a failure.

use icetank_core::World;
use icetank_core::energy::EnergyState;
use icetank_core::stepper::{CpuStepper, Stepper};
use icetank_gpu::{Gpu, GpuStepper};

pub fn gpu() -> Option<GpuStepper> {
    single_threaded_lavapipe();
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

/// Mesa's lavapipe runs each dispatch on worker threads of its own, as many as there are
/// cores. The tests run two at a time on two cores, where those workers only contend with the
/// other test, and a step of a few thousand elements costs the threads' handoff more than its
/// shaders: lavapipe runs each test's shaders on the test's own thread (LP_NUM_THREADS=0,
/// which other drivers ignore), unless the caller chose otherwise. On 2 cores this binary
/// took 134 s so, against 167 s with lavapipe's workers.
fn single_threaded_lavapipe() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("LP_NUM_THREADS").is_none() {
            // SAFETY: the driver reads the variable when a GPU opens, and every GPU of these
            // tests opens through `gpu()`, after this (the Once holds the others back); the
            // tests read the environment only through std, which locks it.
            unsafe { std::env::set_var("LP_NUM_THREADS", "0") };
        }
    });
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

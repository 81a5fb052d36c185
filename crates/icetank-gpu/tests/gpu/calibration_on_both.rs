//! The virtual tests of a calibration on the GPU against the same tests on the CPU: a
//! calibration run on either backend measures the same material.

use crate::harness;

use icetank_core::bonds::BondParameters;
use icetank_core::calibration::{Loading, Method, Specimen, cantilever_at, plate_deflection};
use icetank_core::lattice::radius_for_layers;
use icetank_core::stepper::CpuStepper;

/// Soft model ice (E_p = 1.5 MPa) whose bonds fail at `strength`, Pa.
fn bonds(strength: f64) -> BondParameters {
    BondParameters {
        modulus: 1.5e6,
        poisson: 0.3,
        normal_strength: strength,
        shear_strength: strength,
        friction: 0.2,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    }
}

/// The one-layer floating sheet, h = 0.03 m: a cantilever of 34 elements, a plate of 837.
fn one_layer() -> Specimen {
    Specimen { density: 924.0, method: Method::Cantilever, ..Specimen::new(radius_for_layers(0.03, 1), 1) }
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a / b - 1.0).abs() <= 1e-9, "{what}: {a:e} on the GPU against {b:e} on the CPU");
}

/// The in-situ cantilever settles in water (the tip is chosen from the settled positions the
/// GPU brings back), is loaded down by a towed roller until its tip parts from the clamped
/// sheet; the plate test ramps an external load on its patch between pieces of steps. Each
/// measures what the CPU does to rounding (on lavapipe: σ_f within 3e-13, the plate's
/// deflection within 3e-15, relative), bonds breaking at the same steps.
#[test]
fn the_basins_virtual_tests_measure_the_same_material_on_both_backends() {
    let Some(mut gpu) = harness::gpu() else { return };
    let s = one_layer();
    let b = bonds(20e3);
    let (cpu, _) = cantilever_at(b, &s, Loading::Down, true, 0.05, &mut CpuStepper).unwrap();
    let (dev, _) = cantilever_at(b, &s, Loading::Down, true, 0.05, &mut gpu).unwrap();
    assert!(cpu.failure_travel > 0.0, "the cantilever did not break: {cpu:?}");
    assert_eq!(dev.steps, cpu.steps, "the cantilever parted at another step");
    close(dev.failure_travel, cpu.failure_travel, "cantilever's failure travel");
    close(dev.strength, cpu.strength, "cantilever's σ_f");
    close(dev.modulus, cpu.modulus, "cantilever's modulus");
    // The same stepper takes up the next test's world (the plate, at another element count).
    let (cpu, _) = plate_deflection(bonds(1e12), &s, &mut CpuStepper).unwrap();
    let (dev, _) = plate_deflection(bonds(1e12), &s, &mut gpu).unwrap();
    assert_eq!((dev.steps, dev.bonds_broken), (cpu.steps, 0));
    close(dev.deflection, cpu.deflection, "plate's deflection");
    close(dev.modulus, cpu.modulus, "plate's modulus");
}

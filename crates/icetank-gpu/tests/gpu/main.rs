//! The GPU stepper's tests, one binary (each binary that links wgpu costs a fat-LTO link):
//! against the CPU reference on the same worlds, and the engine's closed-form physics on both
//! steppers through one harness.

mod against_cpu;
mod calibration_on_both;
mod harness;
mod motion_ring;
mod physics_on_both;

//! # icetank-gpu
//!
//! The GPU stepper of the numerical ice tank: the step of [`icetank_core::World`] in wgpu
//! compute shaders, in 64-bit floats, on any Vulkan adapter with `SHADER_F64` (NVIDIA and AMD
//! GPUs; Mesa's lavapipe without one). It is the same physics as the CPU engine, pass for pass,
//! each kernel a `.wgsl` file in `src/kernels/` beside this crate's Rust, citing what it
//! implements; the CPU code stays the reference and the tests hold the kernels to it.
//!
//! ## What runs where
//! On the GPU, every step: the half kick and drift, the sphere–sphere contact pass, the bond
//! pass with failure, the per-element gather of gravity, applied loads, bonds, contacts, the
//! tank's planes and the water, the second half kick, the Verlet-list trigger, the
//! sphere–mesh contacts of the structures with their loads, and the crushing of contacts.
//! On the GPU too, at events: the neighbour-list rebuild when anything has moved half the skin
//! (a cell sort over the elements' bounds, each element's pairs sorted, the tangential history
//! carried over, the incidence binned and sorted: the CPU's list, pair for pair) with the
//! list of the elements near enough a tank plane to hold springs on it, the
//! incidence again when failed bonds join the contact list, and the structures' triangle
//! candidates (after each rebuild, and when a structure has moved half the skin: the CPU's
//! lists, element for element), and the elements crushed away (their energy booked, their
//! bonds broken, in the CPU's order; the host books their log).
//! The locality reorder (every `reorder_every` rebuilds) is shared: the host sorts its copy of
//! the world by cell from the device's positions, and the device's buffers follow the order it
//! sends.
//! On the host, at events: the candidates after a reorder (the host has the positions then),
//! and the bookkeeping of a bond failure and of an element crushed away, from their records:
//! the failure log, the pairs that join the contact list.
//!
//! The energy budget is booked on the GPU too: each element books its share of the step
//! (its bonds' and contacts' dashpots, sliding, crushing and fracture, its walls, water and
//! applied load, the structures' work), and a fixed tree adds the step's sum to the ledger,
//! which comes back with the rest of the state.
//!
//! ## Determinism
//! No floating-point atomics: every element gathers its own entries in a fixed order, bond
//! failures are sorted by bond on the host; the list builder's integer atomics only count and
//! bin, and what they binned is sorted before it is used. A run is bit-identical from run to
//! run on one device; it differs from the CPU at the rounding level (a fused multiply–add the
//! driver may form, the water's arc cosine).

mod candidates;
pub mod device;
mod lists;
pub mod motion;
mod plane_list;
mod profile;
mod reorder;
mod scan;
pub mod stepper;

pub use device::{AdapterReport, Gpu, GpuError, adapters};
pub use stepper::{GpuStepper, MemoryHeld, MemoryPlan, Traffic};

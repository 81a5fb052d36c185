//! # icetank-core
//!
//! The physics of the numerical ice tank: model ice as equal spheres in hexagonal close
//! packing glued by breakable parallel bonds, rigid triangle-mesh structures with prescribed
//! motion, tank walls and simplified hydrodynamics. No files, no CLI: pure and testable from
//! memory.
//!
//! ## Units and signs
//! SI throughout (m, kg, s, N, Pa). z points up; the still-water surface is z = 0 unless
//! [`water::Water::level`] says otherwise; the towing direction is +x. The load on a structure
//! ([`structures::StructureLoad`]) is the force the ice exerts on it, so a structure towed in
//! +x meets F_x < 0.
//!
//! ## How it works: one step ([`world::World::step`])
//! 1. Half kick and drift of every free element (velocity Verlet); prescribed elements move
//!    with their velocity, clamped ones stay.
//! 2. Structures move along their prescribed motion.
//! 3. Neighbours: when anything moved more than half the skin, the cell grid and the contact
//!    list are rebuilt (every few rebuilds after sorting elements by cell for locality), and
//!    triangle candidates of each structure are found through the grid.
//! 4. Forces: sphere–sphere contacts (pair pass), parallel bonds with failure (bond pass),
//!    then one per-element gather of gravity, applied loads, walls, bonds and contacts, then
//!    water (buoyancy and drag), then sphere–mesh contacts and the structure loads.
//! 5. Second half kick.
//! 6. The energy each pass put in or took out over the step is booked
//!    ([`energy::EnergyLedger`]).
//! 7. Every few steps, guards stop the run on a non-finite state, runaway overlap, an
//!    element leaving the tank or a jump of the kinetic energy.
//!
//! Every pass either writes slot i alone or computes into an ordered buffer that is summed in
//! a fixed order, so results are bit-identical for any number of threads.

pub mod analysis;
pub mod bench;
pub mod bonds;
pub mod calibration;
pub mod contact;
pub mod energy;
pub mod integrator;
pub mod kernel;
pub mod lattice;
pub mod math;
pub mod neighbour;
pub mod parallel;
pub mod particles;
pub mod stepper;
pub mod structures;
pub mod water;
pub mod world;

pub use math::{Real, Vec3};
pub use world::{
    ContactMaterial, EngineError, MotionExtremes, Phase, Plane, Reordering, StateSummary, World, WorldParameters,
};

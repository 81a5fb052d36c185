//! The world: every particle, bond, contact, wall and structure, and the time step.

use crate::bonds::{BondBreak, BondOutput, BondParameters, Bonds, Incidence};
use crate::contact::geometry::{contact_sphere_plane, contact_sphere_sphere};
use crate::contact::{
    ContactInput, ContactLaw, damping_ratio_for_restitution, effective_mass, sphere_sphere_stiffness,
    sphere_wall_stiffness,
};
use crate::energy::{EnergyLedger, EnergyState};
use crate::kernel::Kernel;
use crate::math::{PairKey, Real, Vec3};
use crate::neighbour::{CellGrid, Neighbours, cell_order};
use crate::parallel::REDUCE_CHUNK;
use crate::particles::{ParticleKind, Particles};
use crate::structures::{MeshForce, SphereState, Structure, StructureLoad, mesh_force};
use crate::water::{Water, buoyancy_potential, water_load};
use crate::{par_chunks_mut, par_iter, par_iter_mut};
#[cfg(feature = "parallel")]
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Contact properties of the ice elements (SPEC §2.3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactMaterial {
    /// Element modulus E_p, Pa (contact stiffness k_n = π E_p R / 2, walls k_w = π E_p R).
    pub modulus: Real,
    pub poisson: Real,
    /// Ice–ice friction μ.
    pub friction: Real,
    /// Coefficient of restitution e of every contact.
    pub restitution: Real,
    /// Crushing strength σ_cr of the ice, Pa (physics.md "Crushing"): no contact between
    /// elements or with a structure carries more than σ_cr π r², no bond more than σ_cr π R̄² in
    /// compression, and an element crushed to half its radius is crushed away. None: the
    /// elements never crush.
    #[serde(default)]
    pub crushing_strength: Option<Real>,
}

impl ContactMaterial {
    /// Largest elastic normal force of a contact of smaller radius `r_min`, N (σ_cr π r_min²;
    /// infinite when the ice does not crush).
    #[inline]
    pub fn crushing_force(&self, r_min: Real) -> Real {
        self.crushing_strength.map_or(Real::INFINITY, |s| s * std::f64::consts::PI * r_min * r_min)
    }
}

/// Crushed depth, as a fraction of its radius, at which an element is crushed away.
pub const CRUSHED_AWAY_DEPTH: Real = 0.5;

/// A rigid plane (tank wall or floor): the half-space behind `point` along −`normal` is solid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    pub point: Vec3,
    /// Unit normal pointing into the fluid/ice side.
    pub normal: Vec3,
    pub friction: Real,
}

/// Numerical parameters of the step, with units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldParameters {
    /// Time step Δt, s.
    pub dt: Real,
    /// Gravity, m/s² (−9.81 ẑ).
    pub gravity: Vec3,
    /// Verlet skin, m: lists are rebuilt once anything has moved half of it.
    pub skin: Real,
    /// Neighbour rebuilds between locality reorderings (0: never reorder).
    pub reorder_every: u32,
    /// Mass-proportional viscous damping c, 1/s (force −c m v): 0 in physical runs, used by
    /// quasi-static virtual tests.
    pub background_damping: Real,
    /// Steps between blow-up checks.
    pub guard_every: u64,
    /// Largest allowed contact overlap as a fraction of the smaller radius.
    pub max_overlap: Real,
    /// Box particles must stay in, m (None: unbounded).
    pub bounds: Option<(Vec3, Vec3)>,
    /// Largest allowed growth of the free elements' kinetic energy from one guard check to the
    /// next, as a factor. A numerical instability grows by many orders of magnitude within a
    /// hundred steps; physical loading cannot.
    pub max_energy_growth: Real,
    /// Speed, m/s, below which kinetic energy is never called a jump: the growth is measured
    /// from at least ½ M v² with M the mass of all free elements (a sheet settling from rest
    /// must not trip the guard).
    pub energy_floor_speed: Real,
}

impl Default for WorldParameters {
    fn default() -> Self {
        WorldParameters {
            dt: 1e-5,
            gravity: Vec3::new(0.0, 0.0, -crate::math::GRAVITY),
            skin: 0.0,
            reorder_every: 20,
            background_damping: 0.0,
            guard_every: 100,
            max_overlap: 0.5,
            bounds: None,
            max_energy_growth: 100.0,
            energy_floor_speed: 0.1,
        }
    }
}

/// What the guards ([`World::check_guards`]) and the recorders' extremes read of the state,
/// summed over the elements: a stepper that keeps the state on its device sums it there and
/// brings back this instead of the motion ([`World::state_summary`] is the reference).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateSummary {
    /// Every position, velocity and spin is finite.
    pub all_finite: bool,
    /// The largest overlap of a sphere–sphere contact's spring (its overlap less its crushed
    /// depth) over the smaller radius, 0 when none overlaps.
    pub worst_overlap: Real,
    /// The box of all positions, m.
    pub lower: Vec3,
    pub upper: Vec3,
    /// Kinetic energy of the free elements, J, and their mass, kg.
    pub kinetic: Real,
    pub free_mass: Real,
    pub extremes: MotionExtremes,
}

/// The fastest free element and the highest above the water (above z = 0 without water).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionExtremes {
    /// Speed, m/s, and slot of the fastest free element (the first of equals); none without
    /// free elements.
    pub fastest: Option<(Real, usize)>,
    /// Height above the water level, m, and slot of the highest free element.
    pub highest: Option<(Real, usize)>,
}

/// A run stopped because the state is no longer physical.
#[derive(Clone, Debug, PartialEq, thiserror::Error, Serialize, Deserialize)]
pub enum EngineError {
    #[error(
        "step {step} (t = {time:.6} s): element {label} has a non-finite {what}. Likely cause: the time step \
         {dt:.3e} s is too large for the stiffness (critical estimate {dt_critical:.3e} s). Fix: lower run.dt or use \"auto\""
    )]
    NonFinite { step: u64, time: Real, label: u32, what: String, dt: Real, dt_critical: Real },
    #[error(
        "step {step} (t = {time:.6} s): elements {labels:?} overlap by {ratio:.2} of their radius (limit {limit:.2}). \
         Likely cause: the time step {dt:.3e} s is too large for E_p (critical estimate {dt_critical:.3e} s), or a \
         structure moves too fast. Fix: lower run.dt"
    )]
    Overlap { step: u64, time: Real, labels: (u32, u32), ratio: Real, limit: Real, dt: Real, dt_critical: Real },
    #[error(
        "step {step} (t = {time:.6} s): element {label} left the tank at ({x:.3}, {y:.3}, {z:.3}) m. Likely cause: \
         an explosion of the lattice (time step too large: critical estimate {dt_critical:.3e} s) or a missing wall"
    )]
    Escaped { step: u64, time: Real, label: u32, x: Real, y: Real, z: Real, dt_critical: Real },
    #[error(
        "step {step} (t = {time:.6} s): the kinetic energy of the ice jumped from {before:.3e} J to {after:.3e} J \
         within {steps} steps (limit: {limit}×); the fastest element is {label} at {speed:.3} m/s. Likely cause: \
         a numerical instability, the time step {dt:.3e} s being too large for E_p (critical estimate \
         {dt_critical:.3e} s). Fix: lower run.dt or use \"auto\""
    )]
    EnergyJump {
        step: u64,
        time: Real,
        before: Real,
        after: Real,
        steps: u64,
        limit: Real,
        label: u32,
        speed: Real,
        dt: Real,
        dt_critical: Real,
    },
}

/// Phases of the step that can be run alone ([`World::run_phase`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Grid and contact-list rebuild (forced).
    Neighbours,
    /// Sphere–sphere contact pass.
    Contacts,
    /// Bond update and failure pass.
    Bonds,
    /// Per-element gather of gravity, walls, bonds and contacts.
    Gather,
    /// Sphere–mesh contacts and structure loads.
    Mesh,
}

/// A renumbering of the particles by the locality reorder: new slot `k` holds the particle of
/// old slot `order[k]`, `new_slot[old]` is the inverse, and new bond `k` is old bond
/// `bond_order[k]`. The contacts and the structures' candidates keep their places; their slots
/// follow `new_slot`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reordering {
    pub order: Vec<u32>,
    pub new_slot: Vec<u32>,
    pub bond_order: Vec<u32>,
}

/// Wall-clock time spent in each phase of the step.
#[derive(Clone, Copy, Debug, Default)]
pub struct PhaseTimes {
    pub neighbours: Duration,
    pub contacts: Duration,
    pub bonds: Duration,
    pub mesh: Duration,
    pub water: Duration,
    pub integration: Duration,
}

impl PhaseTimes {
    /// The phases by name, in the step's order of the report.
    pub fn named(&self) -> [(&'static str, Duration); 6] {
        [
            ("neighbours", self.neighbours),
            ("contacts", self.contacts),
            ("bonds", self.bonds),
            ("mesh", self.mesh),
            ("water", self.water),
            ("integration", self.integration),
        ]
    }
}

/// The whole simulated state. Serialising it is a checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct World {
    pub params: WorldParameters,
    pub bond_parameters: BondParameters,
    pub material: ContactMaterial,
    pub water: Option<Water>,
    pub particles: Particles,
    pub bonds: Bonds,
    pub bond_incidence: Incidence,
    pub neighbours: Neighbours,
    pub planes: Vec<Plane>,
    /// Tangential spring of particle i on plane p at `i * planes.len() + p`, N.
    pub plane_springs: Vec<Vec3>,
    pub structures: Vec<Structure>,
    /// Simulated time, s.
    pub time: Real,
    pub steps: u64,
    /// Bond failures not yet taken by a recorder.
    pub breaks: Vec<BondBreak>,
    /// Bonds broken since the start.
    pub broken: usize,
    /// Elements crushed away since the start, and their mass, kg.
    crushed: (u64, Real),
    /// (slot, crushed depth) of every crushed contact, the scan of [`World::crush_away`]: kept
    /// so that the step allocates nothing.
    #[serde(skip)]
    crush_scan: Vec<(u32, Real)>,
    /// Work done on the ice and energy taken out of it since the world was built.
    pub energy: EnergyLedger,
    /// What the passes of the current step booked, added to `energy` when the step ends.
    #[serde(skip)]
    step_energy: EnergyLedger,
    ready: bool,
    rebuilds_since_reorder: u32,
    /// Free elements' kinetic energy at the last guard check, J, and its step.
    guard_energy: (Real, u64),
    #[serde(skip)]
    pub timings: PhaseTimes,
    /// The instruction set of the vectorised passes; not part of the state (a checkpoint
    /// resumes with the fastest the machine has).
    #[serde(skip)]
    kernel: Kernel,
}

impl World {
    pub fn new(params: WorldParameters, bond_parameters: BondParameters, material: ContactMaterial) -> Self {
        World {
            params,
            bond_parameters,
            material,
            water: None,
            particles: Particles::default(),
            bonds: Bonds::default(),
            bond_incidence: Incidence::default(),
            neighbours: Neighbours::new(params.skin),
            planes: Vec::new(),
            plane_springs: Vec::new(),
            structures: Vec::new(),
            time: 0.0,
            steps: 0,
            breaks: Vec::new(),
            broken: 0,
            crushed: (0, 0.0),
            crush_scan: Vec::new(),
            energy: EnergyLedger::default(),
            step_energy: EnergyLedger::default(),
            ready: false,
            rebuilds_since_reorder: 0,
            guard_energy: (0.0, 0),
            timings: PhaseTimes::default(),
            kernel: Kernel::detect(),
        }
    }

    /// The instruction set the vectorised passes run with.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Runs the vectorised passes with `kernel`; every kernel gives the same bits
    /// ([`crate::kernel`]). Fails when this processor lacks its instructions.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), crate::kernel::KernelError> {
        self.kernel = crate::kernel::checked(kernel)?;
        Ok(())
    }

    /// Critical time-step estimate of the current state, s.
    pub fn critical_time_step(&self) -> Real {
        crate::integrator::critical_time_step(
            &self.particles,
            &self.bonds,
            &self.bond_parameters,
            self.material.modulus,
        )
    }

    /// Builds lists and initial forces; called by the first `step` (or explicitly after
    /// changing particles or bonds by hand).
    pub fn prepare(&mut self) {
        let n = self.particles.len();
        if self.neighbours.skin <= 0.0 {
            let r_max = self.particles.radii.iter().cloned().fold(0.0, f64::max);
            self.neighbours.skin = if self.params.skin > 0.0 { self.params.skin } else { 0.2 * r_max };
        }
        self.plane_springs.resize(n * self.planes.len(), Vec3::ZERO);
        self.bond_incidence = Incidence::build(n, &self.bonds.a, &self.bonds.b);
        self.neighbours.reference.clear();
        for s in &mut self.structures {
            s.candidates.built_at = None;
        }
        self.update_neighbours().expect("a fresh world has no moved particles");
        self.compute_forces();
        // The first forces end no step: nothing to book.
        self.step_energy = EnergyLedger::default();
        self.guard_energy = (self.free_kinetic_energy().0, self.steps);
        self.ready = true;
    }

    /// Advances one step Δt (STYLE "The step"; crate docs list the phases).
    pub fn step(&mut self) -> Result<(), EngineError> {
        if !self.ready {
            self.prepare();
        }
        let t0 = Instant::now();
        self.kick_and_drift();
        self.move_structures();
        self.timings.integration += t0.elapsed();
        let t1 = Instant::now();
        self.update_neighbours()?;
        self.timings.neighbours += t1.elapsed();
        self.compute_forces();
        let t2 = Instant::now();
        self.kick();
        self.timings.integration += t2.elapsed();
        self.energy = self.energy + std::mem::take(&mut self.step_energy);
        if self.material.crushing_strength.is_some() {
            self.crush_away();
        }
        self.time += self.params.dt;
        self.steps += 1;
        if self.steps.is_multiple_of(self.params.guard_every.max(1)) {
            self.check()?;
            self.check_energy()
        } else {
            Ok(())
        }
    }

    /// Whether [`World::prepare`] has run since the particles or bonds were last changed by hand.
    pub fn is_prepared(&self) -> bool {
        self.ready
    }

    /// The guards the step runs every `guard_every` steps: [`World::check`] and the
    /// kinetic-energy jump, for a stepper that advances the world by other means.
    pub fn check_guards(&mut self) -> Result<(), EngineError> {
        self.check()?;
        self.check_energy()
    }

    /// Translational plus rotational kinetic energy of the free elements, J, and their mass, kg.
    fn free_kinetic_energy(&self) -> (Real, Real) {
        let p = &self.particles;
        let free = |i: usize| p.kinds[i] == ParticleKind::Free;
        let energy = crate::parallel::sum_indexed(p.len(), 0.0, |i| {
            if free(i) {
                0.5 * p.masses[i] * p.velocities[i].length_squared()
                    + 0.5 * p.inertias[i] * p.angular_velocities[i].length_squared()
            } else {
                0.0
            }
        });
        let mass = crate::parallel::sum_indexed(p.len(), 0.0, |i| if free(i) { p.masses[i] } else { 0.0 });
        (energy, mass)
    }

    /// Whether free elements of mass `mass` (kg) holding kinetic energy `energy` (J) have
    /// jumped: grown by more than `max_energy_growth` since the last check, measured from at
    /// least the floor energy.
    fn energy_jumps(&self, energy: Real, mass: Real) -> bool {
        let floor = 0.5 * mass * self.params.energy_floor_speed * self.params.energy_floor_speed;
        energy > self.params.max_energy_growth * self.guard_energy.0.max(floor)
    }

    /// Energy-jump guard: the free elements' kinetic energy may not grow by more than
    /// `max_energy_growth` between two checks (measured from at least the floor energy).
    fn check_energy(&mut self) -> Result<(), EngineError> {
        let (energy, mass) = self.free_kinetic_energy();
        let jumped = self.energy_jumps(energy, mass);
        let (before, since) = self.guard_energy;
        self.guard_energy = (energy, self.steps);
        if !jumped {
            return Ok(());
        }
        let p = &self.particles;
        let (speed, i) = (0..p.len())
            .filter(|&i| p.kinds[i] == ParticleKind::Free)
            .map(|i| (p.velocities[i].length(), i))
            .fold((0.0, 0), |best, c| if c.0 > best.0 { c } else { best });
        Err(EngineError::EnergyJump {
            step: self.steps,
            time: self.time,
            before,
            after: energy,
            steps: self.steps - since,
            limit: self.params.max_energy_growth,
            label: p.labels[i],
            speed,
            dt: self.params.dt,
            dt_critical: self.critical_time_step(),
        })
    }

    /// What the guards and the recorders read of the state, as [`StateSummary`] defines it:
    /// the reference for a stepper that sums it on its own device.
    pub fn state_summary(&self) -> StateSummary {
        let p = &self.particles;
        let all_finite = (0..p.len())
            .all(|i| p.positions[i].is_finite() && p.velocities[i].is_finite() && p.angular_velocities[i].is_finite());
        let worst_overlap = self.worst_spring_overlap().0;
        let lower = p.positions.iter().fold(Vec3::splat(Real::MAX), |m, x| m.min(*x));
        let upper = p.positions.iter().fold(Vec3::splat(-Real::MAX), |m, x| m.max(*x));
        let (kinetic, free_mass) = self.free_kinetic_energy();
        StateSummary { all_finite, worst_overlap, lower, upper, kinetic, free_mass, extremes: self.motion_extremes() }
    }

    /// The guards of [`World::check_guards`] on a summary of the state: true when they pass,
    /// and the energy guard then records the summary's kinetic energy for its next check. False
    /// when one of them would stop the run: the caller then brings the state home and runs
    /// [`World::check_guards`], which names the element.
    pub fn guards_pass(&mut self, s: &StateSummary) -> bool {
        let inside = self.params.bounds.is_none_or(|(lo, hi)| s.lower.cmpge(lo).all() && s.upper.cmple(hi).all());
        let pass = s.all_finite
            && s.worst_overlap <= self.params.max_overlap
            && inside
            && !self.energy_jumps(s.kinetic, s.free_mass);
        if pass {
            self.guard_energy = (s.kinetic, self.steps);
        }
        pass
    }

    /// The fastest free element and the highest above the water now.
    pub fn motion_extremes(&self) -> MotionExtremes {
        let p = &self.particles;
        let level = self.water.map_or(0.0, |w| w.level);
        let mut seen = MotionExtremes::default();
        for i in (0..p.len()).filter(|&i| p.kinds[i] == ParticleKind::Free) {
            let (speed, height) = (p.velocities[i].length(), p.positions[i].z - level);
            if seen.fastest.is_none_or(|(v, _)| speed > v) {
                seen.fastest = Some((speed, i));
            }
            if seen.highest.is_none_or(|(z, _)| height > z) {
                seen.highest = Some((height, i));
            }
        }
        seen
    }

    /// Runs one phase of the step on the current state (for kernel benchmarks).
    pub fn run_phase(&mut self, phase: Phase) {
        if !self.ready {
            self.prepare();
        }
        match phase {
            Phase::Neighbours => {
                self.neighbours.reference.clear();
                let _ = self.update_neighbours();
            }
            Phase::Contacts => self.sphere_contacts(),
            Phase::Bonds => self.bond_pass(),
            Phase::Gather => self.gather_forces(),
            Phase::Mesh => self.mesh_contacts(),
        }
    }

    /// Advances `n` steps, stopping at the first error.
    pub fn run_steps(&mut self, n: u64) -> Result<(), EngineError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    fn kick_and_drift(&mut self) {
        let half = 0.5 * self.params.dt;
        let dt = self.params.dt;
        let p = &mut self.particles;
        par_iter_mut!(p.positions)
            .zip(par_iter_mut!(p.velocities))
            .zip(par_iter_mut!(p.angular_velocities))
            .enumerate()
            .for_each(|(i, ((x, v), w))| match p.kinds[i] {
                ParticleKind::Free => {
                    *v += p.forces[i] * (half / p.masses[i]);
                    *w += p.torques[i] * (half / p.inertias[i]);
                    *x += *v * dt;
                }
                ParticleKind::Prescribed => *x += *v * dt,
                ParticleKind::Clamped | ParticleKind::Crushed => {
                    *v = Vec3::ZERO;
                    *w = Vec3::ZERO;
                }
            });
    }

    fn kick(&mut self) {
        let half = 0.5 * self.params.dt;
        let p = &mut self.particles;
        par_iter_mut!(p.velocities).zip(par_iter_mut!(p.angular_velocities)).enumerate().for_each(|(i, (v, w))| {
            if p.kinds[i] == ParticleKind::Free {
                *v += p.forces[i] * (half / p.masses[i]);
                *w += p.torques[i] * (half / p.inertias[i]);
            }
        });
    }

    fn move_structures(&mut self) {
        for s in &mut self.structures {
            s.advance(self.time, self.params.dt);
        }
    }

    /// Rebuilds the contact list when anything moved more than half the skin (reordering
    /// particles by cell every `reorder_every` rebuilds), and the triangle candidates of
    /// structures that moved.
    fn update_neighbours(&mut self) -> Result<(), EngineError> {
        let moved = self.neighbours.max_displacement(&self.particles.positions);
        if moved > 0.5 * self.neighbours.skin || !moved.is_finite() {
            self.rebuild_neighbours()?;
        }
        self.update_candidates();
        Ok(())
    }

    /// Whether the next [`World::rebuild_neighbours`] also sorts the particles for locality
    /// (and so renumbers every slot).
    pub fn reorder_due(&self) -> bool {
        self.params.reorder_every > 0 && self.rebuilds_since_reorder.is_multiple_of(self.params.reorder_every)
    }

    /// Rebuilds the contact list now (reordering particles by cell every `reorder_every`
    /// rebuilds), as the step does once anything has moved half the skin: for a stepper that
    /// watches the displacement itself ([`crate::stepper`]). A blown-up state is an error.
    pub fn rebuild_neighbours(&mut self) -> Result<(), EngineError> {
        let moved = self.neighbours.max_displacement(&self.particles.positions);
        let r_max = self.particles.radii.iter().cloned().fold(0.0, f64::max);
        // (A NaN displacement fails `moved.is_finite()`.)
        if self.ready && (!moved.is_finite() || moved >= 10.0 * r_max) {
            // Nothing moves a diameter in a few steps unless the state has blown up.
            self.check()?;
        }
        if self.reorder_due() {
            let _ = self.reorder();
        }
        self.rebuilds_since_reorder += 1;
        self.neighbours.rebuild(&self.particles, &self.bonds, &self.bond_incidence);
        for s in &mut self.structures {
            s.candidates.built_at = None;
        }
        Ok(())
    }

    /// The host's part of a rebuild whose contact list a stepper built on its own device
    /// ([`crate::stepper`]): counts it as [`World::rebuild_neighbours`] does and invalidates the
    /// structures' candidates. When the host's positions are the device's (`positions_current`),
    /// it also makes the rebuild's blow-up check, its grid (which the candidate search uses) and
    /// its reference positions. A rebuild that is due a reorder is recorded by
    /// [`World::record_reordering_rebuild`].
    pub fn record_rebuild(&mut self, positions_current: bool) -> Result<(), EngineError> {
        debug_assert!(!self.reorder_due(), "a reordering rebuild is recorded by record_reordering_rebuild");
        if positions_current {
            let moved = self.neighbours.max_displacement(&self.particles.positions);
            let r_max = self.particles.radii.iter().cloned().fold(0.0, f64::max);
            if self.ready && (!moved.is_finite() || moved >= 10.0 * r_max) {
                self.check()?;
            }
            self.neighbours.rebuild_grid(&self.particles);
            self.neighbours.reference.clone_from(&self.particles.positions);
        }
        self.count_rebuild();
        Ok(())
    }

    /// The host's part of a rebuild that is due a reorder, when a stepper's device holds the
    /// state and builds the contact list ([`crate::stepper`]): with the host's positions the
    /// device's, sorts the particles by cell as [`World::rebuild_neighbours`] does, renumbering
    /// every slot of the host's copy (its older parts as well, so that they stay in step with
    /// the device's), and counts the rebuild. Returns the renumbering for the device to follow.
    /// The state is not checked for a blow-up: the caller's device found none, or the caller
    /// runs [`World::rebuild_neighbours`] instead.
    pub fn record_reordering_rebuild(&mut self) -> Reordering {
        debug_assert!(self.reorder_due(), "a rebuild that is not due a reorder is recorded by record_rebuild");
        let reordering = self.reorder();
        self.neighbours.rebuild_grid(&self.particles);
        self.neighbours.reference.clone_from(&self.particles.positions);
        self.count_rebuild();
        reordering
    }

    fn count_rebuild(&mut self) {
        self.rebuilds_since_reorder += 1;
        self.neighbours.builds += 1;
        for s in &mut self.structures {
            s.candidates.built_at = None;
        }
    }

    /// Finds the triangle candidates of every structure that has moved half the skin since
    /// its last search (or whose list a rebuild invalidated), as the step does after the
    /// neighbour check.
    pub fn update_candidates(&mut self) {
        let skin = self.neighbours.skin;
        let p = &self.particles;
        for s in &mut self.structures {
            if s.needs_candidates(skin) {
                s.find_candidates(&self.neighbours.grid, &p.positions, &p.radii, &p.labels, 2.0 * skin, 0.5 * skin);
            }
        }
    }

    /// Sorts particles by grid cell for memory locality and remaps every slot reference.
    fn reorder(&mut self) -> Reordering {
        let r_max = self.particles.radii.iter().cloned().fold(0.0, f64::max);
        let grid = CellGrid::build(&self.particles.positions, 2.0 * r_max + self.neighbours.skin);
        let order = cell_order(&grid, &self.particles.positions);
        let mut new_slot = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_slot[o as usize] = k as u32;
        }
        self.particles.permute(&order);
        let np = self.planes.len();
        if np > 0 {
            let old = std::mem::take(&mut self.plane_springs);
            self.plane_springs =
                order.iter().flat_map(|&o| old[o as usize * np..(o as usize + 1) * np].iter().copied()).collect();
        }
        let bond_order = self.bonds.remap(&new_slot);
        self.bond_incidence = Incidence::build(self.particles.len(), &self.bonds.a, &self.bonds.b);
        self.neighbours.remap(&new_slot);
        for s in &mut self.structures {
            s.remap(&new_slot);
        }
        Reordering { order, new_slot, bond_order }
    }

    fn compute_forces(&mut self) {
        let t = Instant::now();
        self.sphere_contacts();
        self.timings.contacts += t.elapsed();
        let t = Instant::now();
        self.bond_pass();
        self.timings.bonds += t.elapsed();
        let t = Instant::now();
        self.gather_forces();
        self.timings.integration += t.elapsed();
        let t = Instant::now();
        self.water_forces();
        self.timings.water += t.elapsed();
        let t = Instant::now();
        self.mesh_contacts();
        self.timings.mesh += t.elapsed();
    }

    /// Mass seen by a contact: infinite for clamped and prescribed elements.
    #[inline]
    fn dynamic_mass(p: &Particles, i: usize) -> Real {
        if p.kinds[i] == ParticleKind::Free { p.masses[i] } else { f64::INFINITY }
    }

    /// Effective mass and moment of inertia of a pair as its damping sees them; a pair of
    /// which neither element is free uses the elements' own masses (the forces are ignored,
    /// but must stay finite).
    #[inline]
    pub(crate) fn pair_inertia(p: &Particles, i: usize, j: usize) -> (Real, Real) {
        let free = |k: usize| p.kinds[k] == ParticleKind::Free;
        if free(i) || free(j) {
            let m = |k: usize| if free(k) { p.masses[k] } else { f64::INFINITY };
            let q = |k: usize| if free(k) { p.inertias[k] } else { f64::INFINITY };
            (effective_mass(m(i), m(j)), effective_mass(q(i), q(j)))
        } else {
            (effective_mass(p.masses[i], p.masses[j]), effective_mass(p.inertias[i], p.inertias[j]))
        }
    }

    /// Unbonded sphere–sphere contacts, one pair per slot of the contact list.
    fn sphere_contacts(&mut self) {
        let p = &self.particles;
        let m = self.material;
        let zeta = damping_ratio_for_restitution(m.restitution);
        let dt = self.params.dt;
        let c = &mut self.neighbours.contacts;
        let (a, b) = (&c.a, &c.b);
        // Returns what the contact's dashpot, sliding and crushing took over the step, J.
        let contact = |k: usize, spring: &mut Vec3, crushed: &mut Real, out: &mut BondOutput| -> [Real; 3] {
            let (i, j) = (a[k] as usize, b[k] as usize);
            let (pi, pj) = (p.positions[i], p.positions[j]);
            let (ri, rj) = (p.radii[i], p.radii[j]);
            let gone = p.kinds[i] == ParticleKind::Crushed || p.kinds[j] == ParticleKind::Crushed;
            let Some((overlap, n_ab, _)) = contact_sphere_sphere(pi, ri, pj, rj).filter(|_| !gone) else {
                *spring = Vec3::ZERO;
                *crushed = 0.0;
                *out = BondOutput::default();
                return [0.0; 3];
            };
            let xc = pi + n_ab * (ri - 0.5 * overlap);
            let vi = p.velocities[i] + p.angular_velocities[i].cross(xc - pi);
            let vj = p.velocities[j] + p.angular_velocities[j].cross(xc - pj);
            let kn = sphere_sphere_stiffness(m.modulus, ri, rj);
            let law = ContactLaw::new(kn, m.poisson, zeta, m.friction).crushing_at(m.crushing_force(ri.min(rj)));
            let res = law.force(ContactInput {
                overlap,
                normal: -n_ab,
                relative_velocity: vi - vj,
                spring: *spring,
                effective_mass: Self::pair_inertia(p, i, j).0,
                dt,
                crushed: *crushed,
            });
            *spring = res.spring;
            *crushed = res.crushed;
            *out = BondOutput { force_on_a: res.force, torque_on_a: (xc - pi).cross(res.force) };
            [res.damped, res.slid, res.crushing]
        };
        let sums: Vec<[Real; 3]> = par_chunks_mut!(c.springs, REDUCE_CHUNK)
            .zip(par_chunks_mut!(c.crushed, REDUCE_CHUNK))
            .zip(par_chunks_mut!(c.outputs, REDUCE_CHUNK))
            .enumerate()
            .map(|(ci, ((springs, crushed), outputs))| {
                let mut sum = [0.0; 3];
                for (o, ((spring, crushed), out)) in springs.iter_mut().zip(crushed).zip(outputs.iter_mut()).enumerate()
                {
                    let booked = contact(ci * REDUCE_CHUNK + o, spring, crushed, out);
                    sum = [sum[0] + booked[0], sum[1] + booked[1], sum[2] + booked[2]];
                }
                sum
            })
            .collect();
        for [damped, slid, crushing] in sums {
            self.step_energy.contact_damping += damped;
            self.step_energy.friction += slid;
            self.step_energy.crushing += crushing;
        }
    }

    /// Bond update and failure; failures are logged and the pair joins the contact list.
    fn bond_pass(&mut self) {
        use crate::bonds::pass::{self, PassContext};
        const CHUNK: usize = 1024;
        let law = crate::bonds::BondLaw::new(&self.bond_parameters);
        let kernel = self.kernel;
        let bonds = &mut self.bonds;
        let cx = PassContext {
            law: &law,
            particles: &self.particles,
            a: &bonds.a,
            b: &bonds.b,
            rest_lengths: &bonds.rest_lengths,
            dt: self.params.dt,
            time: self.time,
            crushing_strength: self.material.crushing_strength.unwrap_or(Real::INFINITY),
        };
        type Chunk<'a> = (usize, ((&'a mut [crate::bonds::StateBlock], &'a mut [BondOutput]), &'a mut [bool]));
        let chunk_pass =
            |(ci, ((states, outputs), intact)): Chunk| pass::chunk(kernel, &cx, ci * CHUNK, states, outputs, intact);
        const BLOCKS: usize = CHUNK / crate::bonds::BondStates::BLOCK;
        #[cfg(feature = "parallel")]
        let chunks: Vec<ChunkBreaks> = {
            use rayon::prelude::*;
            bonds
                .states
                .blocks_mut()
                .par_chunks_mut(BLOCKS)
                .zip(bonds.outputs.par_chunks_mut(CHUNK))
                .zip(bonds.intact.par_chunks_mut(CHUNK))
                .enumerate()
                .map(chunk_pass)
                .collect()
        };
        #[cfg(not(feature = "parallel"))]
        let chunks: Vec<ChunkBreaks> = bonds
            .states
            .blocks_mut()
            .chunks_mut(BLOCKS)
            .zip(bonds.outputs.chunks_mut(CHUNK))
            .zip(bonds.intact.chunks_mut(CHUNK))
            .enumerate()
            .map(chunk_pass)
            .collect();
        let mut any = false;
        let mut broke = Vec::new();
        for (events, damped, released) in chunks {
            self.step_energy.bond_damping += damped;
            self.step_energy.fracture += released;
            broke.extend(events);
        }
        for (k, event) in broke {
            any = true;
            self.bonds.intact_count -= 1;
            self.broken += 1;
            self.neighbours.contacts.push_broken_bond(self.bonds.a[k], self.bonds.b[k]);
            self.breaks.push(event);
        }
        if any {
            self.neighbours.contacts.rebuild_incidence(self.particles.len());
        }
    }

    /// Per-particle sum of gravity, applied loads, damping, walls, bonds and contacts, each
    /// particle gathering its own entries in a fixed order.
    fn gather_forces(&mut self) {
        let mut forces = std::mem::take(&mut self.particles.forces);
        let mut torques = std::mem::take(&mut self.particles.torques);
        let mut plane_springs = std::mem::take(&mut self.plane_springs);
        let p = &self.particles;
        let g = self.params.gravity;
        let damping = self.params.background_damping;
        let dt = self.params.dt;
        let bonds = &self.bonds;
        let bond_inc = &self.bond_incidence;
        let contacts = &self.neighbours.contacts;
        let planes = &self.planes;
        let np = planes.len();
        let m = self.material;
        let zeta = damping_ratio_for_restitution(m.restitution);
        // Returns what the element's walls, background damping and applied load booked over
        // the step (J), and the work a prescribed element did on the ice through its bonds
        // and contacts.
        let gather = |i: usize, force: &mut Vec3, torque: &mut Vec3, springs: &mut [Vec3]| -> EnergyLedger {
            let v = p.velocities[i];
            let mut booked = EnergyLedger::default();
            let mut f = p.masses[i] * g + p.external_forces[i] - v * (damping * p.masses[i]);
            if p.kinds[i] == ParticleKind::Free {
                booked.work += p.external_forces[i].dot(v) * dt;
                booked.drag += damping * p.masses[i] * v.length_squared() * dt;
            }
            let mut t = Vec3::ZERO;
            let pos = &p.positions;
            let (bf, bt) = gather_pairs(bond_inc.of(i), &bonds.a, &bonds.outputs, pos, pos[i]);
            let (cf, ct) = gather_pairs(contacts.incidence.of(i), &contacts.a, &contacts.outputs, pos, pos[i]);
            f += bf + cf;
            t += bt + ct;
            if p.kinds[i] == ParticleKind::Prescribed {
                booked.work -= (bf + cf).dot(v) * dt;
            }
            for (pl, spring) in planes.iter().zip(springs.iter_mut()) {
                let r = p.radii[i];
                match contact_sphere_plane(pos[i], r, pl.point, pl.normal) {
                    None => *spring = Vec3::ZERO,
                    Some((overlap, dist)) => {
                        let arm = -pl.normal * dist;
                        let kn = sphere_wall_stiffness(m.modulus, r);
                        let law = ContactLaw::new(kn, m.poisson, zeta, pl.friction);
                        let res = law.force(ContactInput {
                            overlap,
                            normal: pl.normal,
                            relative_velocity: p.velocities[i] + p.angular_velocities[i].cross(arm),
                            spring: *spring,
                            effective_mass: Self::dynamic_mass(p, i).min(p.masses[i]),
                            dt,
                            crushed: 0.0,
                        });
                        *spring = res.spring;
                        f += res.force;
                        t += arm.cross(res.force);
                        if p.kinds[i] == ParticleKind::Free {
                            booked.contact_damping += res.damped;
                            booked.friction += res.slid;
                        }
                    }
                }
            }
            *force = f;
            *torque = t;
            booked
        };
        let sums: Vec<EnergyLedger> = if np == 0 {
            par_chunks_mut!(forces, REDUCE_CHUNK)
                .zip(par_chunks_mut!(torques, REDUCE_CHUNK))
                .enumerate()
                .map(|(ci, (fs, ts))| {
                    let mut sum = EnergyLedger::default();
                    for (o, (f, t)) in fs.iter_mut().zip(ts.iter_mut()).enumerate() {
                        sum = sum + gather(ci * REDUCE_CHUNK + o, f, t, &mut []);
                    }
                    sum
                })
                .collect()
        } else {
            par_chunks_mut!(forces, REDUCE_CHUNK)
                .zip(par_chunks_mut!(torques, REDUCE_CHUNK))
                .zip(par_chunks_mut!(plane_springs, REDUCE_CHUNK * np))
                .enumerate()
                .map(|(ci, ((fs, ts), ss))| {
                    let mut sum = EnergyLedger::default();
                    for (o, ((f, t), s)) in fs.iter_mut().zip(ts.iter_mut()).zip(ss.chunks_mut(np)).enumerate() {
                        sum = sum + gather(ci * REDUCE_CHUNK + o, f, t, s);
                    }
                    sum
                })
                .collect()
        };
        for booked in sums {
            self.step_energy = self.step_energy + booked;
        }
        self.plane_springs = plane_springs;
        self.particles.forces = forces;
        self.particles.torques = torques;
    }

    fn water_forces(&mut self) {
        let Some(w) = self.water else { return };
        let p = &mut self.particles;
        let (pos, vel, spin, radii, vol, kinds) =
            (&p.positions, &p.velocities, &p.angular_velocities, &p.radii, &p.volumes, &p.kinds);
        let dt = self.params.dt;
        let sums: Vec<Real> = par_chunks_mut!(p.forces, REDUCE_CHUNK)
            .zip(par_chunks_mut!(p.torques, REDUCE_CHUNK))
            .enumerate()
            .map(|(ci, (fs, ts))| {
                let mut drag = 0.0;
                for (o, (f, t)) in fs.iter_mut().zip(ts.iter_mut()).enumerate() {
                    let i = ci * REDUCE_CHUNK + o;
                    let (wf, wt, power) = water_load(&w, pos[i], vel[i], spin[i], radii[i], vol[i]);
                    *f += wf;
                    *t += wt;
                    if kinds[i] == ParticleKind::Free {
                        drag += power * dt;
                    }
                }
                drag
            })
            .collect();
        self.step_energy.drag += sums.into_iter().sum::<Real>();
    }

    /// Sphere–mesh contacts per structure: forces into an ordered buffer, then added to the
    /// spheres and summed into the structure load in a fixed order.
    fn mesh_contacts(&mut self) {
        let dt = self.params.dt;
        let zeta = damping_ratio_for_restitution(self.material.restitution);
        let material = self.material;
        for si in 0..self.structures.len() {
            let friction = self.structures[si].friction;
            let law_for = |r: Real| {
                let kn = sphere_wall_stiffness(material.modulus, r);
                ContactLaw::new(kn, material.poisson, zeta, friction).crushing_at(material.crushing_force(r))
            };
            // The buffers live in the structure (sized when candidates are found): taken out for
            // the pass and put back, so the step allocates nothing here.
            let mut outputs = std::mem::take(&mut self.structures[si].outputs);
            let mut springs = std::mem::take(&mut self.structures[si].candidates.springs);
            let mut crushed = std::mem::take(&mut self.structures[si].candidates.crushed);
            let s = &self.structures[si];
            let p = &self.particles;
            let cand = &s.candidates;
            outputs.resize(cand.active.len(), MeshForce::default());
            let histories = par_iter_mut!(springs).zip(par_iter_mut!(crushed));
            par_iter_mut!(outputs).zip(histories).enumerate().for_each(|(k, (out, (spring, crushed)))| {
                let i = cand.active[k] as usize;
                if p.kinds[i] == ParticleKind::Crushed {
                    (*out, *spring, *crushed) = (MeshForce::default(), Vec3::ZERO, 0.0);
                    return;
                }
                let tris = &cand.triangles[cand.start[k] as usize..cand.start[k + 1] as usize];
                let state = SphereState {
                    position: p.positions[i],
                    velocity: p.velocities[i],
                    spin: p.angular_velocities[i],
                    radius: p.radii[i],
                    mass: Self::dynamic_mass(p, i).min(p.masses[i]),
                };
                let (o, history) = mesh_force(s, tris, state, (*spring, *crushed), &law_for(p.radii[i]), dt);
                *out = o;
                (*spring, *crushed) = history;
            });
            let mut load = StructureLoad::default();
            let s = &mut self.structures[si];
            let active = &s.candidates.active;
            if let Some(panels) = s.panel_forces.as_mut() {
                panels.iter_mut().for_each(|p| *p = 0.0);
                for o in outputs.iter().filter(|o| o.in_contact) {
                    panels[o.panel as usize] += o.normal_force;
                }
            }
            let mut booked = EnergyLedger::default();
            for (k, o) in outputs.iter().enumerate() {
                if o.in_contact {
                    let i = active[k] as usize;
                    self.particles.forces[i] += o.force;
                    self.particles.torques[i] += o.torque;
                    load.force -= o.force;
                    load.moment += o.moment_on_structure;
                    load.contacts += 1;
                    if self.particles.kinds[i] == ParticleKind::Free {
                        booked.work += o.force.dot(s.velocity) * dt;
                        booked.contact_damping += o.damped;
                        booked.friction += o.slid;
                        booked.crushing += o.crushing;
                    }
                }
            }
            self.step_energy = self.step_energy + booked;
            s.candidates.springs = springs;
            s.candidates.crushed = crushed;
            s.outputs = outputs;
            s.load = load;
        }
    }

    /// Blow-up guards: non-finite state, excessive overlap, particles out of bounds.
    pub fn check(&self) -> Result<(), EngineError> {
        let p = &self.particles;
        let dt_critical = self.critical_time_step();
        let bad = par_iter!(p.positions)
            .zip(par_iter!(p.velocities))
            .zip(par_iter!(p.angular_velocities))
            .position_first_compat(|((x, v), w)| !(x.is_finite() && v.is_finite() && w.is_finite()));
        if let Some(i) = bad {
            let what = if !p.positions[i].is_finite() {
                "position"
            } else if !p.velocities[i].is_finite() {
                "velocity"
            } else {
                "angular velocity"
            };
            return Err(EngineError::NonFinite {
                step: self.steps,
                time: self.time,
                label: p.labels[i],
                what: what.into(),
                dt: self.params.dt,
                dt_critical,
            });
        }
        let c = &self.neighbours.contacts;
        let worst = self.worst_spring_overlap();
        if worst.0 > self.params.max_overlap {
            let k = worst.1;
            return Err(EngineError::Overlap {
                step: self.steps,
                time: self.time,
                labels: (p.labels[c.a[k] as usize], p.labels[c.b[k] as usize]),
                ratio: worst.0,
                limit: self.params.max_overlap,
                dt: self.params.dt,
                dt_critical,
            });
        }
        if let Some((lo, hi)) = self.params.bounds
            && let Some(i) = (0..p.len()).find(|&i| !(p.positions[i].cmpge(lo).all() && p.positions[i].cmple(hi).all()))
        {
            let x = p.positions[i];
            return Err(EngineError::Escaped {
                step: self.steps,
                time: self.time,
                label: p.labels[i],
                x: x.x,
                y: x.y,
                z: x.z,
                dt_critical,
            });
        }
        Ok(())
    }

    /// The largest overlap of a sphere–sphere contact's spring over the smaller radius, and
    /// the contact (the first of equals); (0, 0) when none overlaps. The spring's share of the
    /// overlap: crushed depth is ice that is gone, not a spring pressed too far.
    fn worst_spring_overlap(&self) -> (Real, usize) {
        let p = &self.particles;
        let c = &self.neighbours.contacts;
        let mut worst = (0.0, 0usize);
        for k in 0..c.len() {
            let (i, j) = (c.a[k] as usize, c.b[k] as usize);
            if p.kinds[i] == ParticleKind::Crushed || p.kinds[j] == ParticleKind::Crushed {
                continue;
            }
            let rmin = p.radii[i].min(p.radii[j]);
            let overlap = p.radii[i] + p.radii[j] - p.positions[i].distance(p.positions[j]) - c.crushed[k];
            if overlap / rmin > worst.0 {
                worst = (overlap / rmin, k);
            }
        }
        worst
    }

    /// Kinetic energy plus the elastic energy stored in intact bonds, J (no gravity, contact
    /// or water terms: for conservation checks of bonded lattices).
    pub fn lattice_energy(&self) -> Real {
        self.particles.kinetic_energy() + self.bond_elastic_energy()
    }

    /// Elastic energy held by the intact bonds, J.
    fn bond_elastic_energy(&self) -> Real {
        let p = &self.particles;
        let b = &self.bonds;
        let bp = &self.bond_parameters;
        crate::parallel::sum_indexed(b.len(), 0.0, |k| {
            let (i, j) = (b.a[k] as usize, b.b[k] as usize);
            if b.intact[k] {
                let length = p.positions[i].distance(p.positions[j]);
                crate::bonds::bond_energy(bp, &b.states.get(k), p.radii[i], p.radii[j], b.rest_lengths[k], length)
            } else {
                0.0
            }
        })
    }

    /// Energy the free elements hold now: kinetic, elastic (bonds and contacts) and the
    /// potential of gravity and buoyancy, J. Costs about one bond pass.
    pub fn energy_state(&self) -> EnergyState {
        let p = &self.particles;
        let free = |i: usize| p.kinds[i] == ParticleKind::Free;
        let g = self.params.gravity;
        let water = self.water;
        let held = crate::parallel::sum_indexed(p.len(), glam::DVec2::ZERO, |i| {
            if !free(i) {
                return glam::DVec2::ZERO;
            }
            let k = 0.5 * p.masses[i] * p.velocities[i].length_squared()
                + 0.5 * p.inertias[i] * p.angular_velocities[i].length_squared();
            let mut u = -p.masses[i] * g.dot(p.positions[i]);
            if let Some(w) = &water {
                u += buoyancy_potential(w, p.positions[i].z, p.radii[i], p.volumes[i]);
            }
            glam::DVec2::new(k, u)
        });
        let (kinetic, potential) = (held.x, held.y);
        let bonds = self.bond_elastic_energy();
        let m = self.material;
        let law = |kn: Real, friction: Real| ContactLaw::new(kn, m.poisson, 0.0, friction);
        let c = &self.neighbours.contacts;
        let contacts = crate::parallel::sum_indexed(c.len(), 0.0, |k| self.contact_energy(k));
        let np = self.planes.len();
        let walls = crate::parallel::sum_indexed(p.len(), 0.0, |i| {
            let mut e = 0.0;
            for (k, pl) in self.planes.iter().enumerate() {
                if let Some((overlap, _)) = contact_sphere_plane(p.positions[i], p.radii[i], pl.point, pl.normal) {
                    e += law(sphere_wall_stiffness(m.modulus, p.radii[i]), pl.friction).stored_energy(
                        overlap,
                        0.0,
                        self.plane_springs[i * np + k],
                    );
                }
            }
            e
        });
        let meshes: Real = self
            .structures
            .iter()
            .flat_map(|s| s.outputs.iter().zip(&s.candidates.active))
            .filter(|(o, i)| o.in_contact && free(**i as usize))
            .map(|(o, _)| o.stored)
            .sum();
        EnergyState { kinetic, elastic: bonds + contacts + walls + meshes, potential }
    }

    /// Elastic energy held by sphere–sphere contact `k` of the list, J (0 for a pair of which an
    /// element was crushed away).
    fn contact_energy(&self, k: usize) -> Real {
        let p = &self.particles;
        let m = self.material;
        let c = &self.neighbours.contacts;
        let (i, j) = (c.a[k] as usize, c.b[k] as usize);
        if p.kinds[i] == ParticleKind::Crushed || p.kinds[j] == ParticleKind::Crushed {
            return 0.0;
        }
        match contact_sphere_sphere(p.positions[i], p.radii[i], p.positions[j], p.radii[j]) {
            Some((overlap, _, _)) => {
                ContactLaw::new(sphere_sphere_stiffness(m.modulus, p.radii[i], p.radii[j]), m.poisson, 0.0, m.friction)
                    .stored_energy(overlap, c.crushed[k], c.springs[k])
            }
            None => 0.0,
        }
    }

    /// Crushes away every free element whose crushed depth (its share of each sphere contact's,
    /// plus each structure contact's) has reached [`CRUSHED_AWAY_DEPTH`] of its radius: its
    /// bonds fail in crushing, it leaves every contact, and the energy it held (kinetic,
    /// potential, and elastic in its bonds and contacts) is booked as crushing.
    pub fn crush_away(&mut self) {
        let p = &self.particles;
        let c = &self.neighbours.contacts;
        let mut depth = std::mem::take(&mut self.crush_scan);
        depth.clear();
        for k in (0..c.len()).filter(|&k| c.crushed[k] > 0.0) {
            let (i, j) = (c.a[k], c.b[k]);
            let (ri, rj) = (p.radii[i as usize], p.radii[j as usize]);
            depth.push((i, c.crushed[k] * ri / (ri + rj)));
            depth.push((j, c.crushed[k] * rj / (ri + rj)));
        }
        for s in &self.structures {
            let cand = &s.candidates;
            depth.extend(
                (0..cand.active.len()).filter(|&k| cand.crushed[k] > 0.0).map(|k| (cand.active[k], cand.crushed[k])),
            );
        }
        if depth.is_empty() {
            self.crush_scan = depth;
            return;
        }
        depth.sort_unstable_by_key(|d| d.0);
        let mut gone: Vec<usize> = Vec::new();
        for run in depth.chunk_by(|x, y| x.0 == y.0) {
            let i = run[0].0 as usize;
            let total: Real = run.iter().map(|d| d.1).sum();
            if p.kinds[i] == ParticleKind::Free && total >= CRUSHED_AWAY_DEPTH * p.radii[i] {
                gone.push(i);
            }
        }
        self.crush_scan = depth;
        for i in gone {
            self.crush_element(i);
        }
    }

    /// Takes element `i` out of the ice (see [`World::crush_away`]).
    fn crush_element(&mut self, i: usize) {
        let p = &self.particles;
        let mut held = 0.5 * p.masses[i] * p.velocities[i].length_squared()
            + 0.5 * p.inertias[i] * p.angular_velocities[i].length_squared()
            - p.masses[i] * self.params.gravity.dot(p.positions[i]);
        if let Some(w) = &self.water {
            held += buoyancy_potential(w, p.positions[i].z, p.radii[i], p.volumes[i]);
        }
        for &e in self.neighbours.contacts.incidence.of(i) {
            held += self.contact_energy((e >> 1) as usize);
        }
        for s in &self.structures {
            let cand = &s.candidates;
            if let Ok(k) = cand.active.binary_search(&(i as u32))
                && s.outputs.get(k).is_some_and(|o| o.in_contact)
            {
                held += s.outputs[k].stored;
            }
        }
        let entries: Vec<usize> = self.bond_incidence.of(i).iter().map(|&e| (e >> 1) as usize).collect();
        for k in entries {
            if !self.bonds.intact[k] {
                continue;
            }
            let p = &self.particles;
            let (a, b) = (self.bonds.a[k] as usize, self.bonds.b[k] as usize);
            let length = p.positions[a].distance(p.positions[b]);
            let rest = self.bonds.rest_lengths[k];
            held += crate::bonds::bond_energy(
                &self.bond_parameters,
                &self.bonds.states.get(k),
                p.radii[a],
                p.radii[b],
                rest,
                length,
            );
            let midpoint = 0.5 * (p.positions[a] + p.positions[b]);
            self.book_bond_crushed(k, midpoint);
        }
        self.energy.crushing += held;
        self.book_crushed_away(i);
    }

    /// Books intact bond `k` as broken by the crushing away of one of its elements, at the
    /// midpoint of its elements, at the world's time: its flag, its output, the counts, the
    /// log. [`World::crush_away`] books its bonds here, and a stepper that crushes elsewhere
    /// (the GPU's) books those it broke.
    pub fn book_bond_crushed(&mut self, k: usize, midpoint: Vec3) {
        let (a, b) = (self.bonds.a[k] as usize, self.bonds.b[k] as usize);
        self.bonds.intact[k] = false;
        self.bonds.outputs[k] = BondOutput::default();
        self.bonds.intact_count -= 1;
        self.broken += 1;
        self.breaks.push(BondBreak {
            time: self.time,
            labels: (self.particles.labels[a], self.particles.labels[b]),
            position: midpoint,
            mode: crate::bonds::BreakMode::Crushing,
            normal_stress: 0.0,
            shear_stress: 0.0,
        });
    }

    /// Books element `i` as crushed away, once the energy it held is booked and its bonds are
    /// broken: its kind, its motion stopped, the count and the mass. [`World::crush_away`]
    /// books its elements here, and so does a stepper that crushes elsewhere.
    pub fn book_crushed_away(&mut self, i: usize) {
        self.crushed.0 += 1;
        self.crushed.1 += self.particles.masses[i];
        let p = &mut self.particles;
        p.kinds[i] = ParticleKind::Crushed;
        p.velocities[i] = Vec3::ZERO;
        p.angular_velocities[i] = Vec3::ZERO;
    }

    /// Elements crushed away so far and their mass, kg.
    pub fn crushed_away(&self) -> (u64, Real) {
        self.crushed
    }

    /// Slot of each stable label.
    pub fn slot_of_label(&self, label: u32) -> Option<usize> {
        self.particles.labels.iter().position(|&l| l == label)
    }

    /// Contact key helper for tests: the pair of two slots.
    pub fn pair_key(&self, i: usize, j: usize) -> PairKey {
        PairKey::new(self.particles.labels[i], self.particles.labels[j])
    }

    /// Takes the bond failures logged since the last call.
    pub fn take_breaks(&mut self) -> Vec<BondBreak> {
        std::mem::take(&mut self.breaks)
    }
}

/// What one chunk of the bond pass returns: its failures (bond index, event), and the energy
/// its dashpots and its failures took out, J.
use crate::bonds::pass::ChunkBreaks;

/// Force and moment on one element from its pair entries (bonds or contacts) in incidence
/// order: the first element of a pair gets (F, M), the second (−F, −M + d × F), d from first to
/// second; `at` is the element's own position (`pos[b[k]]` on its second-element entries).
#[inline]
fn gather_pairs(entries: &[u32], a: &[u32], outputs: &[BondOutput], pos: &[Vec3], at: Vec3) -> (Vec3, Vec3) {
    let (mut f, mut t) = (Vec3::ZERO, Vec3::ZERO);
    for &e in entries {
        let k = (e >> 1) as usize;
        let o = &outputs[k];
        if e & 1 == 0 {
            f += o.force_on_a;
            t += o.torque_on_a;
        } else {
            let d = at - pos[a[k] as usize];
            f -= o.force_on_a;
            t += d.cross(o.force_on_a) - o.torque_on_a;
        }
    }
    (f, t)
}

/// `position_first` for both rayon and std iterators.
trait PositionFirstCompat: Sized {
    type Item;
    fn position_first_compat<F: Fn(Self::Item) -> bool + Sync + Send>(self, f: F) -> Option<usize>;
}

#[cfg(feature = "parallel")]
impl<I: rayon::iter::IndexedParallelIterator> PositionFirstCompat for I {
    type Item = I::Item;
    fn position_first_compat<F: Fn(Self::Item) -> bool + Sync + Send>(self, f: F) -> Option<usize> {
        self.position_first(f)
    }
}

#[cfg(not(feature = "parallel"))]
impl<I: Iterator> PositionFirstCompat for I {
    type Item = I::Item;
    fn position_first_compat<F: Fn(Self::Item) -> bool + Sync + Send>(mut self, f: F) -> Option<usize> {
        self.position(f)
    }
}

//! The particle store: spheres as structure-of-arrays.

use crate::math::{Real, Vec3};
use serde::{Deserialize, Serialize};

/// How a particle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParticleKind {
    /// Integrated from the forces on it.
    Free,
    /// Fixed in place (velocity and spin zero): ice frozen to the tank walls.
    Clamped,
    /// Moves with its current velocity and spin whatever the forces (a prescribed motion).
    Prescribed,
    /// Crushed away at a structure or between elements (physics.md "Crushing"): at rest where
    /// it was crushed, and part of no bond, contact or load from then on.
    Crushed,
}

/// What a new particle is made of; the store derives mass and inertia.
#[derive(Clone, Copy, Debug)]
pub struct ParticleSpec {
    /// Centre, m.
    pub position: Vec3,
    /// Radius, m.
    pub radius: Real,
    /// Volume the element stands for (its share of the sheet, SPEC §2.1), m³. Mass and buoyancy
    /// both use it.
    pub volume: Real,
    /// Density, kg/m³.
    pub density: Real,
    pub kind: ParticleKind,
    /// Floe or sheet the particle was built in (0 for level ice).
    pub floe: u32,
}

/// Spheres, one slot per particle in every array. Slots are reordered by cell now and then for
/// locality; `labels` keep the identity a particle was created with.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Particles {
    pub positions: Vec<Vec3>,
    pub velocities: Vec<Vec3>,
    pub angular_velocities: Vec<Vec3>,
    /// Total force of the current step, N.
    pub forces: Vec<Vec3>,
    /// Total moment about the centre of the current step, N·m.
    pub torques: Vec<Vec3>,
    /// Applied loads that persist between steps (test loads, indenters), N.
    pub external_forces: Vec<Vec3>,
    pub radii: Vec<Real>,
    pub masses: Vec<Real>,
    /// Moment of inertia (2/5) m R², kg·m².
    pub inertias: Vec<Real>,
    pub volumes: Vec<Real>,
    pub kinds: Vec<ParticleKind>,
    /// Stable identity (creation order), unchanged by reordering.
    pub labels: Vec<u32>,
    pub floes: Vec<u32>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Adds a particle at rest and returns its slot.
    pub fn push(&mut self, spec: ParticleSpec) -> usize {
        let i = self.len();
        let mass = spec.density * spec.volume;
        self.positions.push(spec.position);
        self.velocities.push(Vec3::ZERO);
        self.angular_velocities.push(Vec3::ZERO);
        self.forces.push(Vec3::ZERO);
        self.torques.push(Vec3::ZERO);
        self.external_forces.push(Vec3::ZERO);
        self.radii.push(spec.radius);
        self.masses.push(mass);
        self.inertias.push(0.4 * mass * spec.radius * spec.radius);
        self.volumes.push(spec.volume);
        self.kinds.push(spec.kind);
        self.labels.push(i as u32);
        self.floes.push(spec.floe);
        i
    }

    /// Applies a permutation: new slot `k` takes the particle from old slot `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        let p = crate::parallel::Permutation::new(order.to_vec());
        p.apply(&mut self.positions);
        p.apply(&mut self.velocities);
        p.apply(&mut self.angular_velocities);
        p.apply(&mut self.forces);
        p.apply(&mut self.torques);
        p.apply(&mut self.external_forces);
        p.apply(&mut self.radii);
        p.apply(&mut self.masses);
        p.apply(&mut self.inertias);
        p.apply(&mut self.volumes);
        p.apply(&mut self.kinds);
        p.apply(&mut self.labels);
        p.apply(&mut self.floes);
    }

    /// Slot of each label (inverse of `labels`).
    pub fn slots_by_label(&self) -> Vec<u32> {
        let n = self.labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
        let mut slots = vec![u32::MAX; n];
        for (i, &l) in self.labels.iter().enumerate() {
            slots[l as usize] = i as u32;
        }
        slots
    }

    /// Translational plus rotational kinetic energy, J.
    pub fn kinetic_energy(&self) -> Real {
        crate::parallel::sum_indexed(self.len(), 0.0, |i| {
            0.5 * self.masses[i] * self.velocities[i].length_squared()
                + 0.5 * self.inertias[i] * self.angular_velocities[i].length_squared()
        })
    }
}

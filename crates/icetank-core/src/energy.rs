//! The energy budget of the ice (SPEC §4 `energy.csv`): what the structures put in, what the
//! dashpots, friction, water and fracture take out, and what the ice holds.
//!
//! Every step books the work and the losses of each pass over that step (at the half-step
//! velocities that pass sees), so that at any instant
//!
//! work = dissipated + Δ kinetic + Δ elastic + Δ potential + residual,
//!
//! and the residual measures what the numerics created or lost: the time integration, and
//! any contact whose stored energy jumps (an overlap that appears at depth, a mesh contact
//! that changes its feature).

use crate::math::Real;
use serde::{Deserialize, Serialize};

/// Energy that entered and left the ice since the world was built, J.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Work done on the ice by the structures, by prescribed elements and by applied loads.
    pub work: Real,
    /// Taken out by the bonds' dashpots.
    pub bond_damping: Real,
    /// Taken out by the normal dashpots of contacts (ice–ice, ice–wall, ice–structure).
    pub contact_damping: Real,
    /// Lost to Coulomb sliding in contacts.
    pub friction: Real,
    /// Taken out by the water's drag (and any background damping).
    pub drag: Real,
    /// Released by failing bonds: the elastic energy each held at failure, less what the
    /// contact that replaced it held at once.
    pub fracture: Real,
    /// Taken out by crushing: contacts pressed beyond the crushing force, and the energy
    /// elements crushed away held when they left.
    #[serde(default)]
    pub crushing: Real,
}

impl EnergyLedger {
    /// Everything taken out of the ice, J.
    pub fn dissipated(&self) -> Real {
        self.bond_damping + self.contact_damping + self.friction + self.drag + self.fracture + self.crushing
    }
}

impl std::ops::Add for EnergyLedger {
    type Output = EnergyLedger;
    fn add(self, o: EnergyLedger) -> EnergyLedger {
        EnergyLedger {
            work: self.work + o.work,
            bond_damping: self.bond_damping + o.bond_damping,
            contact_damping: self.contact_damping + o.contact_damping,
            friction: self.friction + o.friction,
            drag: self.drag + o.drag,
            fracture: self.fracture + o.fracture,
            crushing: self.crushing + o.crushing,
        }
    }
}

impl std::ops::Sub for EnergyLedger {
    type Output = EnergyLedger;
    fn sub(self, o: EnergyLedger) -> EnergyLedger {
        EnergyLedger {
            work: self.work - o.work,
            bond_damping: self.bond_damping - o.bond_damping,
            contact_damping: self.contact_damping - o.contact_damping,
            friction: self.friction - o.friction,
            drag: self.drag - o.drag,
            fracture: self.fracture - o.fracture,
            crushing: self.crushing - o.crushing,
        }
    }
}

/// Energy held by the free elements of the ice at one instant, J.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyState {
    /// Translational and rotational kinetic energy.
    pub kinetic: Real,
    /// Elastic energy in intact bonds and in contacts (ice–ice, walls, structures).
    pub elastic: Real,
    /// Potential energy of gravity and buoyancy (zero of gravity at z = 0, of buoyancy clear
    /// of the water).
    pub potential: Real,
}

/// The budget between two instants: the ledger's change and the states at both ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyBalance {
    pub ledger: EnergyLedger,
    pub start: EnergyState,
    pub end: EnergyState,
}

impl EnergyBalance {
    pub fn new(ledger_start: EnergyLedger, start: EnergyState, ledger_end: EnergyLedger, end: EnergyState) -> Self {
        EnergyBalance { ledger: ledger_end - ledger_start, start, end }
    }

    /// Work − (dissipated + Δ kinetic + Δ elastic + Δ potential), J.
    pub fn residual(&self) -> Real {
        self.ledger.work
            - (self.ledger.dissipated()
                + (self.end.kinetic - self.start.kinetic)
                + (self.end.elastic - self.start.elastic)
                + (self.end.potential - self.start.potential))
    }
}

//! One state, several steppers: the [`World`] holds every particle, bond, contact and
//! structure, and a [`Stepper`] advances it. [`CpuStepper`] is the reference: it calls
//! [`World::step`]. Other backends (the GPU one in the `icetank-gpu` crate) keep a copy of the
//! state on their device and leave the world exactly as the steps left it whenever `advance`
//! returns; a caller that asks for less traffic ([`Stepper::set_lazy`]) gets the state back on
//! [`Stepper::sync`], and the energy and the extremes it samples through the stepper.

use crate::energy::EnergyState;
use crate::math::Vec3;
use crate::world::{EngineError, MotionExtremes, World};
use serde::{Deserialize, Serialize};

/// Why a stepper could not advance the world.
#[derive(Debug, thiserror::Error)]
pub enum StepperError {
    /// The state is no longer physical (the guards of [`World::check_guards`]).
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// The world holds something this stepper does not simulate.
    #[error("the {backend} backend cannot run this case: {what}")]
    Unsupported { backend: &'static str, what: String },
    /// The device failed (lost, out of memory, a kernel that would not build).
    #[error("the {backend} backend failed: {what}")]
    Device { backend: &'static str, what: String },
}

/// What one structure felt over a run of steps: the sums of its load and contact count, added
/// step by step in step order by [`Stepper::advance`] (a recorder that averages over a sample
/// interval holds one).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoadSums {
    /// Σ force on the structure, N.
    pub force: Vec3,
    /// Σ moment about its reference point, N·m.
    pub moment: Vec3,
    /// Σ elements in contact.
    pub contacts: f64,
}

/// Advances a world by whole steps Δt.
pub trait Stepper {
    /// `cpu` or `gpu`: what `summary.json` and `bench` record.
    fn backend(&self) -> &'static str;
    /// The device it runs on, in words (the GPU adapter; the CPU's thread count).
    fn device(&self) -> String;
    /// Advances `world` by `steps` steps; on return the world holds the state after them.
    /// Each step's load of structure k is added to `loads[k]` (as many structures as `loads`
    /// holds).
    fn advance(&mut self, world: &mut World, steps: u64, loads: &mut [LoadSums]) -> Result<(), StepperError>;

    /// With `lazy`, `advance` may leave on the device all but the world's time, steps,
    /// structures, structure loads, bond-failure log and guard record: the motion, forces,
    /// bond and contact state and outputs, wall springs and mesh contacts are brought back by
    /// [`Stepper::sync`]. The guards still run at the end of each `advance` (on a
    /// [`crate::StateSummary`] the device sums; where one would trip, the state comes back
    /// and [`World::check_guards`] names the element). For a caller that reads the state only
    /// now and then (the run loop: the energy and extremes at samples and chunks through the
    /// stepper, the rest at frames and checkpoints).
    fn set_lazy(&mut self, _lazy: bool) {}

    /// Brings every part of `world` up to date with the stepper's state.
    fn sync(&mut self, _world: &mut World) -> Result<(), StepperError> {
        Ok(())
    }

    /// The energy the free elements hold now ([`World::energy_state`]), with the world's
    /// energy ledger brought up to date. For a caller that samples the energy often (the run
    /// loop, at every load sample): a stepper that keeps the state on its device sums it
    /// there, and the rest of the world waits for [`Stepper::sync`].
    fn energy_state(&mut self, world: &mut World) -> Result<EnergyState, StepperError> {
        self.sync(world)?;
        Ok(world.energy_state())
    }

    /// The fastest and the highest free element now ([`World::motion_extremes`]): a stepper
    /// that keeps the state on its device finds them there.
    fn motion_extremes(&mut self, world: &mut World) -> Result<MotionExtremes, StepperError> {
        self.sync(world)?;
        Ok(world.motion_extremes())
    }

    /// Says that the caller changed `world` since the last `advance` (a stepper that keeps the
    /// state on its device then takes it up again). Needed only for a change at the same step:
    /// a world at another step or time, or with other counts, is taken up anyway. A lazy
    /// stepper's world must have been brought up to date ([`Stepper::sync`]) before the change:
    /// [`edit_world`] does both.
    fn reload(&mut self) {}

    /// Bytes moved between the host and the stepper's device so far, (up, down); `None` for
    /// a stepper whose state is the host's.
    fn transferred(&self) -> Option<(u64, u64)> {
        None
    }

    /// Memory the stepper's device holds now, (allocated to its buffers, reserved from the
    /// driver), bytes; `None` for a stepper whose state is the host's.
    fn device_memory(&self) -> Option<(u64, u64)> {
        None
    }

    /// Starts measuring where the stepper's time goes, from zero ([`Profiling::Host`],
    /// [`Profiling::Kernels`]), or stops ([`Profiling::Off`]); returns whether it profiles. A
    /// stepper that measures nothing of its own (the CPU's: its phases are
    /// [`World::timings`]) keeps the default and returns `false`. Profiling changes no result.
    fn set_profiling(&mut self, _profiling: Profiling) -> bool {
        false
    }

    /// Where the time went since profiling started; `None` where the stepper does not profile.
    fn profile(&self) -> Option<Profile> {
        None
    }
}

/// Changes `world` between two `advance`s of `stepper`: brings the world up to date from the
/// stepper's device, lets `edit` change it, and has the stepper take it up again at its next
/// step. The one way to change a world a stepper is running (a load the caller applies, a
/// parameter it sets).
pub fn edit_world(
    stepper: &mut dyn Stepper,
    world: &mut World,
    edit: &mut dyn FnMut(&mut World),
) -> Result<(), StepperError> {
    stepper.sync(world)?;
    edit(world);
    stepper.reload();
    Ok(())
}

/// What a stepper measures of where its time goes ([`Stepper::set_profiling`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Profiling {
    #[default]
    Off,
    /// The host's wall time by part of its work: a clock read at each part, which costs
    /// nothing measurable.
    Host,
    /// The host's wall time, and each kernel's time on the device's own clock, where the
    /// device has one. A GPU stepper then records each dispatch as a pass of its own, which
    /// costs the device a little time between the kernels and the host more to record.
    Kernels,
}

/// Where a stepper's time went ([`Stepper::profile`]): each kernel's time on the device's own
/// clock, and the host's wall time in each part of [`Stepper::advance`] and the other calls,
/// waiting on the device included.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// The kernels, in the order they run in a step; empty where the device has no clock.
    pub kernels: Vec<ProfileEntry>,
    /// The parts of the host's work; they do not overlap.
    pub host: Vec<ProfileEntry>,
}

/// One line of a [`Profile`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProfileEntry {
    pub name: String,
    /// Time spent, s.
    pub seconds: f64,
    /// How often it ran (dispatches of a kernel, calls of a part of the host's work).
    pub count: u64,
}

/// The reference stepper: [`World::step`] on the CPU's threads.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuStepper;

impl Stepper for CpuStepper {
    fn backend(&self) -> &'static str {
        "cpu"
    }

    fn device(&self) -> String {
        #[cfg(feature = "parallel")]
        let threads = rayon::current_num_threads();
        #[cfg(not(feature = "parallel"))]
        let threads = 1;
        format!("{threads} CPU thread(s)")
    }

    fn advance(&mut self, world: &mut World, steps: u64, loads: &mut [LoadSums]) -> Result<(), StepperError> {
        for _ in 0..steps {
            world.step()?;
            for (sum, s) in loads.iter_mut().zip(&world.structures) {
                sum.force += s.load.force;
                sum.moment += s.load.moment;
                sum.contacts += s.load.contacts as f64;
            }
        }
        Ok(())
    }
}

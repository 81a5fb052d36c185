//! The GPU stepper: the world's state in device buffers, the passes of the step recorded as
//! compute dispatches, many steps per batch.
//!
//! Data flow of [`GpuStepper::advance`]: the world goes up whole, unless the device already
//! holds it (the world it left at the end of the last `advance`); batches of steps are recorded
//! and submitted (two submissions a batch), each batch ending with a read of the small control
//! block (how many steps ran, why the recording stopped); at an event the device rebuilds the
//! contact list and the plane list itself (lists.rs, plane_list.rs), after renumbering its
//! buffers in the order the host sorted the elements into when the rebuild reorders them
//! (reorder.rs), and finds the structures' candidates (candidates.rs); a bond failure comes
//! down as its record and its pair goes up into the contact list; elements crushed away are
//! taken out on the device, and only its log comes down (crush.wgsl). The world's copies of the
//! contact list and of the candidate lists follow the device's at the next download of their
//! history. The structures' motion goes up once for each step, into a ring (motion.rs). At the
//! end the dynamic state comes down (nothing when lazy: the rest on `sync`) and the host runs
//! the step's guards.

use crate::candidates::{self, CandidateFinder, ListSize};
use crate::device::{Gpu, WORKGROUP, groups, storage_group, storage_layout};
use crate::lists::{Grid, ListBuilder, StepBuffers};
use crate::motion::{MOTION_RING, MotionRing, ring_slot, same_bits};
use crate::plane_list::{PlaneList, blocks_of, plane_floats, with_room};
use crate::profile::{Part, Profiler};
use crate::reorder::{Renumbering, Rows};
use bytemuck::{Pod, Zeroable};
use icetank_core::bonds::{BondBreak, BondOutput, BondState, BreakMode};
use icetank_core::contact::damping_ratio_for_restitution;
use icetank_core::energy::{EnergyLedger, EnergyState};
use icetank_core::math::GRAVITY;
use icetank_core::particles::ParticleKind;
use icetank_core::stepper::{LoadSums, Profile, Profiling, Stepper, StepperError};
use icetank_core::structures::{Candidates, MeshForce, StructureLoad};
use icetank_core::{MotionExtremes, Real, StateSummary, Vec3, World};
use std::f64::consts::PI;
use std::time::Instant;

/// Steps recorded into one batch at most: the host reads the control block once per
/// batch, so this bounds how long it waits before it learns of an event.
pub(crate) const BATCH: u64 = 256;

/// Dispatches in the first submission of a batch, about 32 steps; the rest of the batch is
/// the second. The host submits the first as soon as it has recorded it and records the rest
/// (at most 224 steps, about 20 us each) while the device runs it, which hides that recording
/// on a device that steps in more than about 0.14 ms. Not more parts: each submission has a
/// cost of its own, and two already hide the recording wherever it matters.
const FIRST_SUBMISSION: usize = 256;

/// The fewest steps a batch is cut to after an event (see [`GpuStepper::batch`]).
const SHORTEST_BATCH: u64 = 2;

/// Why the recording stopped (Control.halt in common.wgsl).
const HALT_REBUILD: u32 = 1;
/// A rebuild after an element moved 10 r_max, or to a non-finite position.
const HALT_SUSPECT: u32 = 3;
const HALT_EVENT: u32 = 2;
/// The crushing's log cannot hold the elements due and what they would change (crush.wgsl).
const HALT_LOG_FULL: u32 = 4;
/// An element touched a plane it holds no springs for (gather.wgsl): a defect of the plane list.
const HALT_UNLISTED: u32 = 5;
/// Why a step halted with HALT_EVENT (bits of Control.pending): an element is to be crushed
/// away (a bond failed is the other bit).
const PENDING_CRUSH: u32 = 2;
/// Floats per failure record (bonds.wgsl), and per record of the crushing's log (crush.wgsl).
const FAILURE_FIELDS: usize = 8;
/// The kinds of a record of the crushing's log (crush.wgsl): a bond broke, an element went.
const CRUSHED_BOND: f64 = 3.0;
const ELEMENT_GONE: f64 = 4.0;

/// The constants of the step, field for field the `Params` of common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct Params {
    dt: f64,
    gravity: [f64; 3],
    background_damping: f64,
    n_particles: f64,
    n_bonds: f64,
    n_contacts: f64,
    n_planes: f64,
    failure_capacity: f64,
    half_skin: f64,
    bond_modulus: f64,
    bond_normal_strength: f64,
    bond_shear_strength: f64,
    bond_friction: f64,
    bond_radius_multiplier: f64,
    bond_damping_ratio: f64,
    bond_shear_over_normal: f64,
    bond_shear_ratio: f64,
    bond_twist_ratio: f64,
    crushing_strength: f64,
    has_crushing: f64,
    contact_modulus_pi: f64,
    contact_poisson: f64,
    contact_damping_ratio: f64,
    contact_friction: f64,
    has_water: f64,
    water_level: f64,
    water_current: [f64; 3],
    water_weight: f64,
    water_drag_h: f64,
    water_drag_v: f64,
    water_drag_r: f64,
    suspect_distance: f64,
    has_applied: f64,
}

/// The control block of common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct Control {
    halt: u32,
    pending: u32,
    step: u32,
    failures: u32,
    first: u32,
    /// The Verlet-list trigger of kick_drift (HALT_REBUILD or HALT_SUSPECT): the batch's
    /// end_of_step makes it `halt`, unless the batch ended after a step's opening.
    moved: u32,
}

impl Control {
    /// Bytes of what a batch reads back: all of it (`first` is the host's).
    const OUTCOME: usize = std::mem::size_of::<Control>();

    /// Why the recording stopped: `halt`, or the trigger of a batch that ended after a step's
    /// opening.
    fn stopped_by(&self) -> u32 {
        if self.halt != 0 { self.halt } else { self.moved }
    }
}

/// Every buffer of the step, in binding order (common.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    Params,
    Control,
    Clock,
    State,
    Load,
    External,
    Props,
    Kinds,
    Reference,
    BondPairs,
    BondAxial,
    BondShear,
    BondBend,
    BondIntact,
    BondForce,
    BondTorque,
    Failures,
    BondIncStart,
    BondInc,
    ContactPairs,
    ContactHist,
    ContactOut,
    ContactIncStart,
    ContactInc,
    PlaneSprings,
    MeshTopo,
    MeshGeom,
    MeshDyn,
    MeshMotion,
    ContactEnergy,
    BondEnergy,
    Ledger,
}

const SLOTS: usize = 32;

/// Floats of the ledger's sums, of the energy held (HELD in common.wgsl) and of each of its
/// partial sums, one per workgroup of the per-element passes (BOOKED).
const BOOKED: usize = 7;
/// Floats of the state summary of the guards (SUMMARY in common.wgsl).
const SUMMARY: usize = 14;
/// Floats per structure candidate in mesh_dyn: the history (4), then the output (OUTPUT in
/// mesh.wgsl).
pub(crate) const MESH_HISTORY: usize = 4;
pub(crate) const MESH_OUTPUT: usize = 17;

/// The passes, each a kernel of its own `.wgsl` file.
#[derive(Clone, Copy, Debug)]
enum Pass {
    KickDrift,
    Contacts,
    Bonds,
    Gather,
    Kick,
    EndOfStep,
    Mesh,
    MeshLoad,
    KickStructures,
    SetReference,
    Held,
    HeldTotal,
    Summarise,
    SummaryTotal,
    CrushFlag,
    CrushAway,
}

const PASSES: [(Pass, &str, &str); 16] = [
    (Pass::KickDrift, "integrate", "kick_drift"),
    (Pass::Contacts, "contacts", "contacts"),
    (Pass::Bonds, "bonds", "bonds"),
    (Pass::Gather, "gather", "gather"),
    (Pass::Kick, "integrate", "kick"),
    (Pass::EndOfStep, "energy", "end_of_step"),
    (Pass::Mesh, "mesh", "mesh"),
    (Pass::MeshLoad, "mesh", "mesh_load"),
    (Pass::KickStructures, "mesh", "kick_structures"),
    (Pass::SetReference, "neighbours", "set_reference"),
    (Pass::Held, "energy", "held"),
    (Pass::HeldTotal, "energy", "held_total"),
    (Pass::Summarise, "guards", "summarise"),
    (Pass::SummaryTotal, "guards", "summary_total"),
    (Pass::CrushFlag, "crush", "crush_flag"),
    (Pass::CrushAway, "crush", "crush_away"),
];

fn kernel_source(file: &str) -> String {
    let body = match file {
        "integrate" => include_str!("kernels/integrate.wgsl"),
        "neighbours" => include_str!("kernels/neighbours.wgsl"),
        "contacts" => include_str!("kernels/contacts.wgsl"),
        "bonds" => include_str!("kernels/bonds.wgsl"),
        "gather" => include_str!("kernels/gather.wgsl"),
        "mesh" => include_str!("kernels/mesh.wgsl"),
        "energy" => include_str!("kernels/energy.wgsl"),
        "guards" => include_str!("kernels/guards.wgsl"),
        "crush" => include_str!("kernels/crush.wgsl"),
        other => unreachable!("no kernel file {other}"),
    };
    // What a pass file builds on: the mesh's the triangles' geometry, the crushing the
    // energies held.
    let before = match file {
        "mesh" => include_str!("kernels/geometry.wgsl"),
        "crush" => include_str!("kernels/energy.wgsl"),
        _ => "",
    };
    format!(
        "{}\nconst MOTION_RING: u32 = {MOTION_RING}u;\n{}\n{}\n{before}\n{body}",
        include_str!("kernels/scalar.wgsl"),
        include_str!("kernels/common.wgsl"),
        include_str!("kernels/mesh_layout.wgsl")
    )
}

/// How many items each pass runs over.
#[derive(Clone, Copy, Debug, Default)]
struct Sizes {
    particles: u32,
    bonds: u32,
    contacts: u32,
    structures: u32,
    /// Candidate spheres of all structures.
    candidates: u32,
    /// Elements that hold a block of plane springs (plane_list.rs).
    plane_blocks: u32,
}

/// Advances a [`World`] on the GPU. Pipelines are built once; buffers follow the world's size.
pub struct GpuStepper {
    gpu: Gpu,
    layout: wgpu::BindGroupLayout,
    pipelines: Vec<wgpu::ComputePipeline>,
    buffers: Vec<wgpu::Buffer>,
    bind_group: Option<wgpu::BindGroup>,
    /// Items of the passes.
    sizes: Sizes,
    failure_capacity: usize,
    /// Whether the External buffer holds applied loads (has_applied at its last upload).
    applied: bool,
    /// The world (step, time and sizes) whose state the device holds, when it holds one: the
    /// next `advance` of that world then uploads nothing.
    resident: Option<Stamp>,
    /// Whether `advance` leaves the state on the device (the guards read its summary); the
    /// rest waits for `sync`.
    lazy: bool,
    /// The device's summary of the state at the last guard step of a lazy `advance`, and the
    /// world it belongs to.
    summary: Option<(Stamp, StateSummary)>,
    /// The world's other dynamic parts are older than the device's.
    stale: bool,
    /// The host rebuilt the lists from the device's positions: the next batch copies them
    /// into the reference positions first.
    reference_due: std::cell::Cell<bool>,
    /// Bytes written to and read from the device so far.
    traffic: std::cell::Cell<Traffic>,
    /// Builds the contact list on the device at a rebuild without a reorder.
    lists: ListBuilder,
    /// Whether `lists` binds the step's current buffers.
    lists_bound: bool,
    /// Lists the device has built so far.
    device_builds: u64,
    /// Renumbers the device's buffers at a locality reorder.
    renumbering: Renumbering,
    /// Locality reorders the device has followed so far.
    device_reorders: u64,
    /// Candidate searches the device has made so far.
    device_searches: u64,
    /// Times the whole state went up (the first upload, host checks, host-built lists).
    whole_uploads: u64,
    /// Whether the host builds every list, as it did before the device could.
    host_lists: bool,
    /// The device's contact list (its pairs, its length, its incidence) is newer than the
    /// world's: the next download of the contacts' history brings the pairs first.
    list_stale: std::cell::Cell<bool>,
    /// The device's reference positions are newer than the world's: a full download brings
    /// them.
    reference_stale: std::cell::Cell<bool>,
    /// Finds the structures' candidates on the device.
    finder: CandidateFinder,
    /// Builds the list of the elements that hold plane springs on the device.
    plane_list: PlaneList,
    /// The sizes of the device's candidate lists, structure by structure.
    candidate_sizes: Vec<ListSize>,
    /// The device's candidate lists are newer than the world's: the next download of their
    /// history brings them first.
    candidates_stale: std::cell::Cell<bool>,
    /// The structures' motion that mesh_motion's ring holds: a batch writes only the rest.
    motion_sent: std::cell::RefCell<MotionRing>,
    /// Each structure's accumulated load as mesh_motion holds it, when the host knows it.
    sums_sent: std::cell::RefCell<Vec<[f64; 7]>>,
    /// Where the time goes, while profiling.
    profiler: std::cell::RefCell<Option<Profiler>>,
    /// Steps the next batch records at most. A batch that an event halts has recorded the
    /// steps after it too, and each of their dispatches still runs (every invocation reads the
    /// halt and returns): in a tow that breaks the ice those made ten dispatches for each one
    /// that stepped. So a batch halted early makes the next one twice the steps it ran (at
    /// least [`SHORTEST_BATCH`]), and one that ran all the steps it was let record makes the
    /// next twice as long, up to [`BATCH`]. Where batches end changes no result.
    batch: u64,
}

/// What a stepper has moved between host and device, bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    pub uploaded: u64,
    pub downloaded: u64,
}

/// The device memory a run of a world takes, as the stepper sizes its buffers
/// ([`GpuStepper::memory_plan`]), bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MemoryPlan {
    /// Every buffer, by name, and its bytes, in the stepper's order of slots, then the
    /// scratch of the list builders and of the candidate finder.
    pub buffers: Vec<(String, u64)>,
}

impl MemoryPlan {
    /// All buffers together.
    pub fn total(&self) -> u64 {
        self.buffers.iter().map(|b| b.1).sum()
    }

    /// The largest buffer, by name, and its bytes: the one that must fit the device's
    /// binding limit ([`GpuStepper::binding_limit`]).
    pub fn largest(&self) -> (&str, u64) {
        self.buffers.iter().max_by_key(|b| b.1).map_or(("", 0), |(name, bytes)| (name.as_str(), *bytes))
    }
}

/// The device memory a stepper holds, as the device's allocator reports it
/// ([`GpuStepper::memory_held`]), bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MemoryHeld {
    /// What the live buffers take.
    pub allocated: u64,
    /// The memory blocks the allocator holds from the driver, the live buffers and the free
    /// room between them.
    pub reserved: u64,
    /// What of `allocated` wgpu's own buffers take (its zero-fill source, for one).
    pub internal: u64,
    /// The largest of the stepper's buffers (wgpu's own left out), by name, and its bytes.
    pub largest: (String, u64),
}

/// Which world at which step: what the device's copy of the state belongs to.
type Stamp = (u64, u64, usize, usize, usize);

fn stamp(world: &World) -> Stamp {
    (world.steps, world.time.to_bits(), world.particles.len(), world.bonds.len(), world.neighbours.contacts.len())
}

/// The buffers the steps change, which a full download brings back.
const DYNAMIC: [Slot; 13] = [
    Slot::State,
    Slot::Load,
    Slot::BondAxial,
    Slot::BondShear,
    Slot::BondBend,
    Slot::BondIntact,
    Slot::BondForce,
    Slot::BondTorque,
    Slot::ContactHist,
    Slot::ContactOut,
    Slot::PlaneSprings,
    Slot::MeshDyn,
    Slot::Ledger,
];
/// What a bond failure changes: the contact list and its length (in the parameters).
const CONTACT_LIST: [Slot; 7] = [
    Slot::Params,
    Slot::ContactPairs,
    Slot::ContactHist,
    Slot::ContactOut,
    Slot::ContactIncStart,
    Slot::ContactInc,
    Slot::ContactEnergy,
];
/// What a candidate search changes: the structures' candidate lists and their contact history.
const MESH: [Slot; 3] = [Slot::MeshTopo, Slot::MeshGeom, Slot::MeshDyn];

impl std::fmt::Debug for GpuStepper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GpuStepper({})", self.gpu.adapter)
    }
}

fn device_error(what: impl std::fmt::Display) -> StepperError {
    StepperError::Device { backend: "gpu", what: what.to_string() }
}

impl GpuStepper {
    /// Builds the kernels on `gpu` (a kernel that does not compile is an error here, not at the
    /// first step).
    pub fn new(gpu: Gpu) -> Result<Self, StepperError> {
        let device = &gpu.device;
        let layout = storage_layout(device, SLOTS as u32, "step");
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("step"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut modules = std::collections::BTreeMap::new();
        let mut pipelines = Vec::new();
        for (k, (pass, file, entry)) in PASSES.into_iter().enumerate() {
            // Pipelines are found by `pass as usize`.
            assert_eq!(pass as usize, k, "PASSES lists the passes in their order");
            let module = modules.entry(file).or_insert_with(|| {
                device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(file),
                    source: wgpu::ShaderSource::Wgsl(kernel_source(file).into()),
                })
            });
            pipelines.push(device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            }));
        }
        let lists = ListBuilder::new(device, include_str!("kernels/scalar.wgsl"));
        let renumbering = Renumbering::new(device, include_str!("kernels/scalar.wgsl"));
        let finder = CandidateFinder::new(device, include_str!("kernels/scalar.wgsl"));
        let plane_list = PlaneList::new(device, include_str!("kernels/scalar.wgsl"));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(device_error(format!("a kernel did not build: {e}")));
        }
        Ok(GpuStepper {
            gpu,
            layout,
            pipelines,
            buffers: Vec::new(),
            bind_group: None,
            sizes: Sizes::default(),
            failure_capacity: 0,
            applied: false,
            resident: None,
            lazy: false,
            summary: None,
            stale: false,
            reference_due: Default::default(),
            traffic: Default::default(),
            lists,
            lists_bound: false,
            device_builds: 0,
            renumbering,
            device_reorders: 0,
            device_searches: 0,
            whole_uploads: 0,
            host_lists: false,
            list_stale: Default::default(),
            reference_stale: Default::default(),
            finder,
            plane_list,
            candidate_sizes: Vec::new(),
            candidates_stale: Default::default(),
            motion_sent: std::cell::RefCell::new(MotionRing::new(0)),
            sums_sent: Default::default(),
            profiler: Default::default(),
            batch: BATCH,
        })
    }

    /// Contact lists the device has built since the stepper was made (the host builds those
    /// of the rebuilds after a suspect move, and all of them when told to).
    pub fn device_builds(&self) -> u64 {
        self.device_builds
    }

    /// Locality reorders the device's buffers have followed since the stepper was made.
    pub fn device_reorders(&self) -> u64 {
        self.device_reorders
    }

    /// Candidate searches the device has made since the stepper was made (the host makes
    /// those after a reorder or a host rebuild, and all of them when it builds every list).
    pub fn device_searches(&self) -> u64 {
        self.device_searches
    }

    /// Times the whole state has gone up since the stepper was made: the first `advance`, and
    /// each event the host handles with the whole state (a rebuild after a suspect move, every
    /// rebuild when the host builds the lists, a world changed by the caller).
    pub fn whole_uploads(&self) -> u64 {
        self.whole_uploads
    }

    /// Has the host build every contact list from the device's positions (the whole state
    /// comes down and goes up at each rebuild), instead of the device: for comparisons.
    pub fn build_lists_on_host(&mut self, on_host: bool) {
        self.host_lists = on_host;
    }

    /// What the guards read of the device's state ([`StateSummary`], summed on the device as
    /// a lazy `advance` sums it), for comparisons with [`World::state_summary`]. `world` is the
    /// world the device holds.
    pub fn state_summary(&self, world: &World) -> Result<StateSummary, StepperError> {
        self.summary_on_device(world)
    }

    /// Bytes moved between host and device since the stepper was made.
    pub fn traffic(&self) -> Traffic {
        self.traffic.get()
    }

    fn count(&self, up: u64, down: u64) {
        let t = self.traffic.get();
        self.traffic.set(Traffic { uploaded: t.uploaded + up, downloaded: t.downloaded + down });
    }

    /// The time now, while profiling.
    fn clock(&self) -> Option<Instant> {
        self.profiler.borrow().is_some().then(Instant::now)
    }

    /// Adds the wall time since `since` (from [`Self::clock`]) to a part of the host's work.
    fn book(&self, part: Part, since: Option<Instant>) {
        if let (Some(t), Some(p)) = (since, self.profiler.borrow_mut().as_mut()) {
            p.book(part, t);
        }
    }

    /// The adapter the stepper runs on.
    pub fn adapter(&self) -> &crate::AdapterReport {
        &self.gpu.adapter
    }

    /// The device memory a run of `world` takes ([`MemoryPlan`]): every buffer of the state as
    /// the stepper sizes it at the first `advance`, with the contact and candidate lists as the
    /// world's first lists make them (built here on a copy when the world is not prepared yet),
    /// their room to grow, and the scratch of the list builders and the candidate finder.
    pub fn memory_plan(world: &World) -> MemoryPlan {
        if !world.is_prepared() {
            let mut prepared = world.clone();
            prepared.prepare();
            return Self::memory_plan(&prepared);
        }
        let data = upload_data(world, failure_capacity(world));
        let mut buffers: Vec<(String, u64)> = data
            .iter()
            .enumerate()
            .map(|(k, d)| {
                let slot = slot_of(k);
                let size = padded_len(buffer_size(world, slot, d) as usize).max(16);
                (format!("{slot:?}"), size + growth_room(slot, size))
            })
            .collect();
        let n = world.particles.len();
        buffers.push(("list builder scratch".into(), ListBuilder::scratch_bytes(n)));
        let blocks = plane_blocks(world).1 as usize;
        buffers.push(("plane list scratch".into(), PlaneList::scratch_bytes(n, world.planes.len(), blocks)));
        let structures = world.structures.len();
        if structures > 0 {
            buffers.push(("candidate finder scratch".into(), CandidateFinder::scratch_bytes(structures, n)));
            // The finder writes a search's lists beside the step's, a quarter larger.
            let lists = buffers
                .iter()
                .filter(|(name, _)| name == "MeshTopo" || name == "MeshDyn")
                .map(|(_, bytes)| *bytes)
                .sum::<u64>();
            buffers.push(("new candidate lists".into(), lists));
        }
        MemoryPlan { buffers }
    }

    /// The device memory the stepper's buffers take now, as the device's allocator reports it
    /// (after the device has freed what was dropped); `None` where the backend reports none.
    pub fn memory_held(&self) -> Option<MemoryHeld> {
        let _ = self.gpu.device.poll(wgpu::PollType::wait_indefinitely());
        let report = self.gpu.device.generate_allocator_report()?;
        let is_internal = |a: &&wgpu::wgt::AllocationReport| a.name.starts_with("(wgpu internal)");
        let largest = report.allocations.iter().filter(|a| !is_internal(a)).max_by_key(|a| a.size);
        let internal = report.allocations.iter().filter(is_internal).map(|a| a.size).sum();
        Some(MemoryHeld {
            allocated: report.total_allocated_bytes,
            reserved: report.total_reserved_bytes,
            internal,
            largest: largest.map(|a| (a.name.clone(), a.size)).unwrap_or_default(),
        })
    }

    /// Whether the device times its kernels for a profile (wgpu `TIMESTAMP_QUERY`).
    pub fn times_kernels(&self) -> bool {
        self.gpu.timestamps
    }

    /// The largest buffer the device binds, bytes.
    pub fn binding_limit(&self) -> u64 {
        self.gpu.max_buffer
    }

    fn too_large(&self, slot: Slot, bytes: u64, elements: usize) -> StepperError {
        device_error(too_large(&self.gpu.adapter.name, &format!("{slot:?}"), bytes, self.gpu.max_buffer, elements))
    }

    /// A new buffer for `slot` of `size` bytes; the lists that grow between full uploads
    /// (contacts, structure candidates) get a quarter more room, so that growing a little does
    /// not make a new buffer each time.
    fn new_buffer(&self, k: Slot, size: u64) -> wgpu::Buffer {
        self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(&format!("{k:?}")),
            size: size + growth_room(k, size),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    }

    /// Binds the step's buffers again, after one of them was replaced.
    fn rebind(&mut self) {
        let buffers: Vec<&wgpu::Buffer> = self.buffers.iter().collect();
        self.bind_group = Some(storage_group(&self.gpu.device, &self.layout, &buffers, "step"));
        self.lists_bound = false;
        self.finder.unbind();
    }

    /// Makes the buffer of `slot` hold at least `bytes`, keeping its first `keep` bytes.
    fn reserve(&mut self, slot: Slot, bytes: u64, keep: u64) -> Result<(), StepperError> {
        let bytes = padded_len(bytes as usize).max(16);
        if self.buffers[slot as usize].size() >= bytes {
            return Ok(());
        }
        if bytes > self.gpu.max_buffer {
            return Err(self.too_large(slot, bytes, self.sizes.particles as usize));
        }
        let buffer = self.new_buffer(slot, bytes);
        if keep > 0 {
            let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(&self.buffers[slot as usize], 0, &buffer, 0, keep);
            self.gpu.queue.submit([encoder.finish()]);
        }
        self.buffers[slot as usize] = buffer;
        self.rebind();
        Ok(())
    }

    /// Binds the list builder to the step's current buffers.
    fn bind_lists(&mut self) {
        if !self.lists_bound {
            let b = |k: Slot| &self.buffers[k as usize];
            let step = StepBuffers {
                bound: [
                    b(Slot::State),
                    b(Slot::Props),
                    b(Slot::Kinds),
                    b(Slot::BondPairs),
                    b(Slot::BondIntact),
                    b(Slot::BondIncStart),
                    b(Slot::BondInc),
                    b(Slot::ContactPairs),
                    b(Slot::ContactHist),
                    b(Slot::ContactIncStart),
                    b(Slot::ContactInc),
                ],
                new_pairs: b(Slot::ContactEnergy),
                new_hist: b(Slot::ContactOut),
            };
            self.lists.bind(&self.gpu, self.sizes.particles as usize, step);
            self.lists_bound = true;
        }
    }

    /// Writes the contact count of the step's parameters.
    fn set_contact_count(&self, contacts: usize) {
        let at = std::mem::offset_of!(Params, n_contacts) as u64;
        self.gpu.queue.write_buffer(&self.buffers[Slot::Params as usize], at, bytemuck::bytes_of(&(contacts as f64)));
        self.count(8, 0);
    }

    /// New lists, built on the device from its positions (lists.rs), which become the
    /// reference positions: the host learns only the list's length, and with structures the
    /// sizes of their new candidate lists, found on the device too (candidates.rs). A rebuild
    /// that is due a reorder first renumbers the elements ([`Self::reorder`]); the positions
    /// come down for it, and the host finds the candidates from them.
    fn rebuild_on_device(&mut self, world: &mut World) -> Result<(), StepperError> {
        let with_structures = !world.structures.is_empty();
        // After a reorder the host's positions are the device's, and the rebuild is recorded.
        let reordered = world.reorder_due();
        if reordered {
            let t = self.clock();
            self.reorder(world)?;
            self.book(Part::Reorders, t);
            self.build_list(world)?;
            if with_structures {
                world.update_candidates();
                self.upload_slots(world, &MESH)?;
            }
        } else {
            self.build_list(world)?;
            world.record_rebuild(false)?;
            self.find_candidates(world)?;
        }
        self.reference_stale.set(!reordered);
        Ok(())
    }

    /// New candidate lists, found on the device from its positions, for the structures that
    /// are due a search (World::update_candidates); the others keep theirs. Only the lists'
    /// sizes come down (8 bytes a structure) and their offsets go up; the world's copy of the
    /// lists follows at the next download of their history.
    fn find_candidates(&mut self, world: &mut World) -> Result<(), StepperError> {
        let skin = world.neighbours.skin;
        let due: Vec<bool> = world.structures.iter().map(|s| s.needs_candidates(skin)).collect();
        if !due.contains(&true) {
            return Ok(());
        }
        let (ns, n) = (world.structures.len(), world.particles.len());
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        self.finder.record_counts(&self.gpu, &mut encoder, world, &due, &finder_buffers(&self.buffers));
        self.gpu.queue.submit([encoder.finish()]);
        let ranges: Vec<(&wgpu::Buffer, u64, usize)> =
            self.finder.totals(ns, n).into_iter().map(|(b, at)| (b, at, 4)).collect();
        let got = self.read_ranges(&ranges)?;
        let up_to: Vec<u32> = got.iter().map(|w| u32::from_le_bytes(w[..4].try_into().expect("four bytes"))).collect();
        let sizes: Vec<ListSize> = (0..ns)
            .map(|s| {
                let before = if s == 0 { (0, 0) } else { (up_to[2 * s - 2], up_to[2 * s - 1]) };
                ListSize { active: up_to[2 * s] - before.0, triangles: up_to[2 * s + 1] - before.1 }
            })
            .collect();
        // The parameters go up twice: for the counts, then with the lists' offsets.
        self.count(2 * CandidateFinder::parameter_bytes(ns), 0);
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        self.finder.record_fill(&self.gpu, &mut encoder, world, &due, &sizes, &finder_buffers(&self.buffers));
        self.gpu.queue.submit([encoder.finish()]);
        // The new lists take the candidate parts of the step's buffers, behind the meshes.
        let base = 4 * static_topo_words(world);
        let [(_, topo_bytes), (_, dyn_bytes)] = self.finder.new_lists(&sizes);
        self.reserve(Slot::MeshTopo, base + topo_bytes, base)?;
        self.reserve(Slot::MeshDyn, dyn_bytes, 0)?;
        let [(topo, _), (dynamic, _)] = self.finder.new_lists(&sizes);
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        if topo_bytes > 0 {
            encoder.copy_buffer_to_buffer(topo, 0, &self.buffers[Slot::MeshTopo as usize], base, topo_bytes);
        }
        if dyn_bytes > 0 {
            encoder.copy_buffer_to_buffer(dynamic, 0, &self.buffers[Slot::MeshDyn as usize], 0, dyn_bytes);
        }
        let headers = candidate_headers(world, &sizes);
        for (s, h) in headers.iter().enumerate() {
            let at = 4 * (1 + HEADER * s + H_ACTIVE) as u64;
            self.gpu.queue.write_buffer(&self.buffers[Slot::MeshTopo as usize], at, bytemuck::cast_slice(h));
            self.count(4 * h.len() as u64, 0);
        }
        self.gpu.queue.submit([encoder.finish()]);
        for (s, &d) in world.structures.iter_mut().zip(&due) {
            if d {
                s.candidates.built_at = Some(s.position);
            }
        }
        self.sizes.candidates = sizes.iter().map(|s| s.active).sum();
        self.candidate_sizes = sizes;
        self.candidates_stale.set(true);
        self.device_searches += 1;
        Ok(())
    }

    /// The device's candidate lists, when they are newer than the world's: the world's lists
    /// take their elements, starts and triangles (their history and output follow in the same
    /// download).
    fn refresh_candidates(&self, world: &mut World) -> Result<(), StepperError> {
        if !self.candidates_stale.get() {
            return Ok(());
        }
        let base = 4 * static_topo_words(world);
        let words: u64 = self.candidate_sizes.iter().map(|s| s.words()).sum();
        let got = self.read_ranges(&[(&self.buffers[Slot::MeshTopo as usize], base, 4 * words as usize)])?;
        let lists: Vec<u32> = bytemuck::pod_collect_to_vec(&got[0]);
        let mut at = 0;
        for (s, size) in world.structures.iter_mut().zip(&self.candidate_sizes) {
            let (a, t) = (size.active as usize, size.triangles as usize);
            let c = &mut s.candidates;
            c.active = lists[at..at + a].to_vec();
            c.start = lists[at + a..at + 2 * a + 1].to_vec();
            c.triangles = lists[at + 2 * a + 1..at + 2 * a + 1 + t].to_vec();
            at += 2 * a + 1 + t;
            c.springs.resize(a, Vec3::ZERO);
            c.crushed.resize(a, 0.0);
            s.outputs.resize(a, MeshForce::default());
        }
        self.candidates_stale.set(false);
        Ok(())
    }

    /// Copies the device's positions into its reference positions (World::rebuild_neighbours).
    fn set_reference(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_bind_group(0, self.bind_group.as_ref(), &[]);
        pass.set_pipeline(&self.pipelines[Pass::SetReference as usize]);
        let (x, y) = groups(self.sizes.particles as u64, WORKGROUP as u64);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Brings the device's reference positions down as the world's positions (24 bytes an
    /// element; the rest of the host's state stays as old as it is between any two downloads
    /// of a lazy run), with the structures' contact history when `mesh`.
    fn download_positions(&self, world: &mut World, mesh: bool) -> Result<(), StepperError> {
        let before = std::mem::take(&mut world.neighbours.reference);
        let slots: &[Slot] = if mesh { &[Slot::Reference, Slot::MeshDyn] } else { &[Slot::Reference] };
        self.download(world, slots)?;
        world.particles.positions = std::mem::replace(&mut world.neighbours.reference, before);
        Ok(())
    }

    /// The locality reorder of a rebuild (World::reorder): the positions come down, the host
    /// sorts its copy of the world by cell ([`World::record_reordering_rebuild`]), and the
    /// device's buffers follow its order (reorder.rs). Up go the orders (8 bytes an element,
    /// 4 a bond) and the bonds' incidence, which the host built (4 bytes an element, 8 a bond).
    /// The contacts keep their places: their pairs take the new slots and their incidence is
    /// built again, so that the list built next carries their history.
    fn reorder(&mut self, world: &mut World) -> Result<(), StepperError> {
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        self.set_reference(&mut encoder);
        self.gpu.queue.submit([encoder.finish()]);
        self.download_positions(world, !world.structures.is_empty())?;
        let r = world.record_reordering_rebuild();
        self.upload_slots(world, &[Slot::BondIncStart, Slot::BondInc])?;
        let orders = [("order", &r.order), ("new slots", &r.new_slot), ("bond order", &r.bond_order)];
        let [order, new_slot, bond_order] = orders.map(|(label, words)| Renumbering::words(&self.gpu, label, words));
        self.count(4 * (r.order.len() + r.new_slot.len() + r.bond_order.len()) as u64, 0);
        self.bind_lists();
        let (n, nb) = (world.particles.len() as u64, world.bonds.len() as u64);
        let b = |k: Slot| &self.buffers[k as usize];
        let rows = |k: Slot, rows: u64, width: u32| Rows { data: b(k), rows, width };
        // Every buffer of the elements follows, the loads too (the step the rebuild stopped
        // resumes from its forces, which write them afresh), so that no buffer is left in the
        // old order.
        let mut element_rows = vec![
            rows(Slot::State, n, 18),
            rows(Slot::Load, n, 12),
            rows(Slot::Props, n, 8),
            rows(Slot::Kinds, n, 1),
            // The column of the plane blocks; the blocks keep their places.
            rows(Slot::PlaneSprings, n, 2),
        ];
        // The applied loads, where the buffer holds them (has_applied).
        if self.applied {
            element_rows.push(rows(Slot::External, n, 6));
        }
        let bond_rows = [
            rows(Slot::BondPairs, nb, 2),
            rows(Slot::BondAxial, nb, 4),
            rows(Slot::BondShear, nb, 6),
            rows(Slot::BondBend, nb, 6),
            rows(Slot::BondIntact, nb, 1),
            rows(Slot::BondForce, nb, 6),
            rows(Slot::BondTorque, nb, 6),
        ];
        // The bonds' energy bookings are written by the next step before it reads them.
        let (bond_scratch, bond_words) = (b(Slot::BondEnergy), b(Slot::BondEnergy).size() / 4);
        let (element_scratch, element_words) = self.lists.column_scratch();
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            let re = &self.renumbering;
            for r in element_rows {
                re.record_rows(&self.gpu, &mut pass, &order, r, element_scratch, element_words);
            }
            for r in bond_rows {
                re.record_rows(&self.gpu, &mut pass, &bond_order, r, bond_scratch, bond_words);
            }
            re.record_pairs(&self.gpu, &mut pass, &new_slot, b(Slot::BondPairs), nb, true);
            re.record_pairs(&self.gpu, &mut pass, &new_slot, b(Slot::ContactPairs), self.sizes.contacts as u64, false);
        }
        let contacts = self.sizes.contacts as usize;
        self.lists.set_parameters(&self.gpu, grid_of(world), contacts);
        self.lists.record_incidence(&mut encoder, n as usize, contacts);
        self.gpu.queue.submit([encoder.finish()]);
        self.device_reorders += 1;
        Ok(())
    }

    /// Builds the contact list and the plane list on the device from its positions and the
    /// old lists' history, and takes its positions as the reference positions.
    fn build_list(&mut self, world: &World) -> Result<(), StepperError> {
        let (n, grid) = (world.particles.len(), grid_of(world));
        let submit = |gpu: &Gpu, encoder: wgpu::CommandEncoder| gpu.queue.submit([encoder.finish()]);
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        self.bind_lists();
        let lists = &self.lists;
        lists.set_parameters(&self.gpu, grid, 0);
        lists.record_counts(&mut encoder, n);
        self.plane_list.bind(&self.gpu, world, plane_list_buffers(&self.buffers));
        self.plane_list.record_counts(&mut encoder);
        submit(&self.gpu, encoder);
        let ((buffer, at), (blocks_buffer, blocks_at)) = (self.lists.total(n), self.plane_list.total());
        let got = self.read_ranges(&[(buffer, at, 4), (blocks_buffer, blocks_at, 4)])?;
        let [total, blocks] = [0, 1].map(|k| u32::from_le_bytes(got[k][..4].try_into().expect("four bytes")) as u64);
        // The new list is filled into the contact output and energy, which the next step
        // writes before it reads them.
        self.reserve(Slot::ContactOut, 48 * total, 0)?;
        self.reserve(Slot::ContactEnergy, 24 * total, 0)?;
        self.plane_list.reserve(&self.gpu, blocks as usize, plane_list_buffers(&self.buffers));
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        self.bind_lists();
        self.lists.record_fill(&mut encoder, n);
        self.plane_list.record_fill(&mut encoder);
        submit(&self.gpu, encoder);
        for (slot, bytes) in [(Slot::ContactPairs, 8), (Slot::ContactHist, 32), (Slot::ContactInc, 8)] {
            self.reserve(slot, bytes * total, 0)?;
        }
        // The new column is kept; the new blocks go in behind it. A buffer that must grow
        // takes room to grow, as the list's scratch does.
        let (column, width) = (8 * n as u64, 24 * world.planes.len() as u64);
        if self.buffers[Slot::PlaneSprings as usize].size() < column + width * blocks {
            self.reserve(Slot::PlaneSprings, column + width * with_room(blocks), column)?;
        }
        self.set_contact_count(total as usize);
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        let b = |k: Slot| &self.buffers[k as usize];
        if total > 0 {
            encoder.copy_buffer_to_buffer(b(Slot::ContactEnergy), 0, b(Slot::ContactPairs), 0, 8 * total);
            encoder.copy_buffer_to_buffer(b(Slot::ContactOut), 0, b(Slot::ContactHist), 0, 32 * total);
            encoder.clear_buffer(b(Slot::ContactOut), 0, Some(48 * total));
        }
        if width * blocks > 0 {
            let new_blocks = self.plane_list.new_blocks();
            encoder.copy_buffer_to_buffer(new_blocks, 0, b(Slot::PlaneSprings), column, width * blocks);
        }
        self.bind_lists();
        let lists = &self.lists;
        lists.set_parameters(&self.gpu, grid, total as usize);
        lists.record_incidence(&mut encoder, n, total as usize);
        self.set_reference(&mut encoder);
        submit(&self.gpu, encoder);
        self.sizes.contacts = total as u32;
        self.sizes.plane_blocks = blocks as u32;
        self.device_builds += 1;
        self.list_stale.set(true);
        self.reference_due.set(false);
        Ok(())
    }

    /// The pairs of failed bonds join the device's contact list at its end, with no history,
    /// and its incidence is built again (CpuStepper: ContactList::push_broken_bond).
    fn append_contacts(&mut self, world: &World, pairs: &[(u32, u32)]) -> Result<(), StepperError> {
        let (old, total) = (self.sizes.contacts as u64, (self.sizes.contacts as usize + pairs.len()) as u64);
        self.reserve(Slot::ContactPairs, 8 * total, 8 * old)?;
        self.reserve(Slot::ContactHist, 32 * total, 32 * old)?;
        self.reserve(Slot::ContactOut, 48 * total, 48 * old)?;
        self.reserve(Slot::ContactEnergy, 24 * total, 0)?;
        self.reserve(Slot::ContactInc, 8 * total, 0)?;
        let new = words(pairs.iter().flat_map(|&(a, b)| [a, b]));
        self.gpu.queue.write_buffer(&self.buffers[Slot::ContactPairs as usize], 8 * old, &new);
        self.count(new.len() as u64, 0);
        self.set_contact_count(total as usize);
        let (n, grid) = (world.particles.len(), grid_of(world));
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        let fresh = total - old;
        encoder.clear_buffer(&self.buffers[Slot::ContactHist as usize], 32 * old, Some(32 * fresh));
        encoder.clear_buffer(&self.buffers[Slot::ContactOut as usize], 48 * old, Some(48 * fresh));
        self.bind_lists();
        let lists = &self.lists;
        lists.set_parameters(&self.gpu, grid, total as usize);
        lists.record_incidence(&mut encoder, n, total as usize);
        self.gpu.queue.submit([encoder.finish()]);
        self.sizes.contacts = total as u32;
        self.list_stale.set(true);
        Ok(())
    }

    /// The device's contact pairs, when they are newer than the world's: the world's list
    /// takes their length and pairs (its history and output follow in the same download) and
    /// builds its incidence, which is the device's.
    fn refresh_list(&self, world: &mut World) -> Result<(), StepperError> {
        if !self.list_stale.get() {
            return Ok(());
        }
        let len = self.sizes.contacts as usize;
        let got = self.read_ranges(&[(&self.buffers[Slot::ContactPairs as usize], 0, 8 * len)])?;
        let pairs: Vec<u32> = bytemuck::pod_collect_to_vec(&got[0]);
        let c = &mut world.neighbours.contacts;
        c.a = pairs.iter().step_by(2).copied().collect();
        c.b = pairs.iter().skip(1).step_by(2).copied().collect();
        c.springs.resize(len, Vec3::ZERO);
        c.crushed.resize(len, 0.0);
        c.outputs.resize(len, BondOutput::default());
        c.rebuild_incidence(world.particles.len());
        self.list_stale.set(false);
        Ok(())
    }

    /// Writes the listed buffers from `world`. A buffer that is too small gets a new, larger
    /// one; nothing needs copying, since the whole buffer is written.
    fn upload_slots(&mut self, world: &World, slots: &[Slot]) -> Result<(), StepperError> {
        let capacity = failure_capacity(world);
        // The world's applied loads are scanned only when they go up; the parameters that go
        // up without them say what the device holds.
        if slots.contains(&Slot::External) {
            self.applied = has_applied(world);
        }
        let data = slot_data(world, slots, capacity, self.applied);
        let needed: Vec<u64> = slots.iter().zip(&data).map(|(&k, d)| buffer_size(world, k, d)).collect();
        if let Some((&slot, &bytes)) = slots.iter().zip(&needed).find(|(_, b)| **b > self.gpu.max_buffer) {
            return Err(self.too_large(slot, bytes, world.particles.len()));
        }
        debug_assert!(
            !self.list_stale.get() || !slots.contains(&Slot::Params) || slots.contains(&Slot::ContactPairs),
            "the contact count goes up only with the list it counts"
        );
        let mut rebind = false;
        if self.buffers.len() != SLOTS {
            assert_eq!(slots.len(), SLOTS, "the first upload writes every buffer");
            self.buffers = slots.iter().zip(&needed).map(|(&k, &size)| self.new_buffer(k, size)).collect();
            rebind = true;
        }
        for (&k, &size) in slots.iter().zip(&needed) {
            if self.buffers[k as usize].size() < size {
                self.buffers[k as usize] = self.new_buffer(k, size);
                rebind = true;
            }
        }
        if rebind {
            self.rebind();
        }
        for (&k, d) in slots.iter().zip(&data) {
            if !d.is_empty() {
                self.gpu.queue.write_buffer(&self.buffers[k as usize], 0, d);
                self.count(d.len() as u64, 0);
            }
        }
        let (device_contacts, device_candidates) = (self.sizes.contacts, self.sizes.candidates);
        let device_blocks = self.sizes.plane_blocks;
        if self.sizes.particles as usize != world.particles.len() {
            self.lists_bound = false;
        }
        self.sizes = sizes_of(world);
        if slots.contains(&Slot::ContactPairs) {
            self.list_stale.set(false);
        } else if self.list_stale.get() {
            self.sizes.contacts = device_contacts;
        }
        self.sizes.plane_blocks =
            if slots.contains(&Slot::PlaneSprings) { plane_blocks(world).1 } else { device_blocks };
        if slots.contains(&Slot::MeshTopo) {
            self.candidate_sizes = list_sizes(world);
            self.candidates_stale.set(false);
        } else if self.candidates_stale.get() {
            self.sizes.candidates = device_candidates;
        }
        if slots.contains(&Slot::Reference) {
            self.reference_due.set(false);
            self.reference_stale.set(false);
        }
        if slots.contains(&Slot::Failures) {
            self.failure_capacity = capacity;
        }
        if slots.contains(&Slot::MeshMotion) {
            *self.motion_sent.get_mut() = MotionRing::new(world.structures.len());
            self.sums_sent.get_mut().clear();
        }
        Ok(())
    }

    /// Writes every buffer from `world`.
    fn upload(&mut self, world: &World) -> Result<(), StepperError> {
        self.whole_uploads += 1;
        let all: Vec<Slot> = (0..SLOTS).map(slot_of).collect();
        self.upload_slots(world, &all)
    }

    /// Copies the listed buffers back, each as bytes of its live length.
    fn read(&self, slots: &[(Slot, usize)]) -> Result<Vec<Vec<u8>>, StepperError> {
        let ranges: Vec<(&wgpu::Buffer, u64, usize)> =
            slots.iter().map(|&(k, len)| (&self.buffers[k as usize], 0, len)).collect();
        self.read_ranges(&ranges)
    }

    /// Copies `len` bytes from `offset` of each listed buffer back (a multiple of four bytes).
    fn read_ranges(&self, ranges: &[(&wgpu::Buffer, u64, usize)]) -> Result<Vec<Vec<u8>>, StepperError> {
        let device = &self.gpu.device;
        let total: u64 = ranges.iter().map(|&(_, _, len)| padded_len(len)).sum();
        self.count(0, total);
        if total == 0 {
            return Ok(ranges.iter().map(|_| Vec::new()).collect());
        }
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read back"),
            size: total,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        let mut offset = 0;
        for &(buffer, from, len) in ranges {
            if len > 0 {
                encoder.copy_buffer_to_buffer(buffer, from, &staging, offset, (len as u64).div_ceil(4) * 4);
            }
            offset += padded_len(len);
        }
        self.gpu.queue.submit([encoder.finish()]);
        staging.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(device_error)?;
        let view = staging.slice(..).get_mapped_range().map_err(device_error)?;
        let mut out = Vec::new();
        let mut offset = 0;
        for &(_, _, len) in ranges {
            out.push(view[offset as usize..offset as usize + len].to_vec());
            offset += padded_len(len);
        }
        Ok(out)
    }

    /// Brings the listed buffers of the dynamic state ([`DYNAMIC`]) down into `world`.
    fn download(&self, world: &mut World, slots: &[Slot]) -> Result<(), StepperError> {
        if slots.contains(&Slot::ContactHist) || slots.contains(&Slot::ContactOut) {
            self.refresh_list(world)?;
        }
        if slots.contains(&Slot::MeshDyn) {
            self.refresh_candidates(world)?;
        }
        let lens: Vec<(Slot, usize)> = slots.iter().map(|&k| (k, live_len(world, &self.sizes, k))).collect();
        let got = self.read(&lens)?;
        for (&k, bytes) in slots.iter().zip(&got) {
            write_back(world, k, bytes);
        }
        Ok(())
    }

    /// Brings the whole dynamic state down ([`DYNAMIC`]), and the reference positions when the
    /// device's are newer.
    fn download_all(&self, world: &mut World) -> Result<(), StepperError> {
        self.download(world, &DYNAMIC)?;
        if self.reference_stale.get() {
            self.download(world, &[Slot::Reference])?;
            self.reference_stale.set(false);
        }
        Ok(())
    }

    /// Records the `full` whole steps of `plan`, which start at step `first` (the first one
    /// from its contact pass on when `resume`), then, when the plan has an open end, the
    /// opening (half kick, drift, list check) of one more; submits them and returns the
    /// control block and each structure's accumulated and last loads.
    fn run_batch(
        &self,
        first: u64,
        plan: &Plan,
        resume: bool,
        sums: &[[f64; 7]],
    ) -> Result<(Control, Vec<[f64; 14]>), StepperError> {
        let recording = self.clock();
        let (full, open_end, motion) = (plan.full, plan.open_end, &plan.motion);
        let queue = &self.gpu.queue;
        let control = Control { first: ring_slot(first) as u32, ..Control::default() };
        queue.write_buffer(&self.buffers[Slot::Control as usize], 0, bytemuck::bytes_of(&control));
        self.count(std::mem::size_of::<Control>() as u64, 0);
        self.send_motion(first, motion, sums);
        let passes = self.batch_passes(full, open_end, resume);
        let profiler = self.profiler.borrow();
        // While profiling on a device with timestamps, each dispatch is a pass of its own that
        // the device times (the same kernels in the same order).
        let timed: Vec<usize> = match profiler.as_ref().filter(|p| p.times_kernels()) {
            None => {
                // In two parts, so the device starts on the first while the host records the
                // rest: the same dispatches in the same queue order.
                let (first, rest) = passes.split_at(FIRST_SUBMISSION.min(passes.len()));
                self.run_passes(first);
                if !rest.is_empty() {
                    self.run_passes(rest);
                }
                Vec::new()
            }
            Some(profiler) => {
                let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
                let mut timed = Vec::new();
                for &p in &passes {
                    let writes = profiler.writes(timed.len());
                    let timing = writes.is_some();
                    let mut pass = encoder
                        .begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: writes });
                    pass.set_bind_group(0, self.bind_group.as_ref(), &[]);
                    self.dispatch(&mut pass, p);
                    if timing {
                        timed.push(p as usize);
                    }
                }
                profiler.record_copy(&mut encoder, timed.len());
                queue.submit([encoder.finish()]);
                timed
            }
        };
        drop(profiler);
        self.book(Part::Recording, recording);
        self.reference_due.set(false);
        // The control block, and of each structure only its two loads (14 floats).
        let kinematics = &self.buffers[Slot::MeshMotion as usize];
        let mut ranges = vec![(&self.buffers[Slot::Control as usize], 0, Control::OUTCOME)];
        ranges.extend((0..motion.len()).map(|s| (kinematics, (s * motion_stride() * 8) as u64, 14 * 8)));
        let waiting = self.clock();
        let got = self.read_ranges(&ranges)?;
        self.book(Part::Waiting, waiting);
        if !timed.is_empty() {
            let reading = self.clock();
            if let Some(p) = self.profiler.borrow_mut().as_mut() {
                p.read(&self.gpu.device, &timed).map_err(device_error)?;
            }
            self.book(Part::Profiling, reading);
        }
        let loads: Vec<[f64; 14]> = got[1..]
            .iter()
            .map(|bytes| {
                let mut l = [0.0; 14];
                l.copy_from_slice(&bytemuck::pod_collect_to_vec::<u8, f64>(bytes));
                l
            })
            .collect();
        *self.sums_sent.borrow_mut() = loads.iter().map(|l| l[..7].try_into().expect("7 sums")).collect();
        let outcome: Control = bytemuck::pod_read_unaligned(&got[0]);
        Ok((Control { halt: outcome.stopped_by(), ..outcome }, loads))
    }

    /// Writes into mesh_motion what the device does not hold yet: each structure's sums, and
    /// the position and velocity at each step of the batch from step `first` on, in runs of
    /// ring slots (the last load is the device's to write).
    fn send_motion(&self, first: u64, motion: &[Vec<[f64; 6]>], sums: &[[f64; 7]]) {
        let queue = &self.gpu.queue;
        let buffer = &self.buffers[Slot::MeshMotion as usize];
        let mut sums_sent = self.sums_sent.borrow_mut();
        let known = sums_sent.len() == sums.len() && sums_sent.iter().zip(sums).all(|(a, b)| same_bits(a, b));
        if !known {
            for (s, sum) in sums.iter().enumerate() {
                queue.write_buffer(buffer, (s * motion_stride() * 8) as u64, bytemuck::cast_slice(sum));
                self.count(8 * 7, 0);
            }
            *sums_sent = sums.to_vec();
        }
        let mut sent = self.motion_sent.borrow_mut();
        for (start, end) in sent.missing(first, motion) {
            let slot = ring_slot(first + start as u64);
            for (s, m) in motion.iter().enumerate() {
                let at = ((s * motion_stride() + 14 + 6 * slot) * 8) as u64;
                queue.write_buffer(buffer, at, bytemuck::cast_slice(&m[start..end]));
                self.count(8 * 6 * (end - start) as u64, 0);
            }
            sent.record(first, motion, start..end);
        }
    }

    /// The passes of a batch of `full` whole steps (the first from its contact pass on when
    /// `resume`), then, with `open_end`, the opening of one more: only those with items.
    fn batch_passes(&self, full: u64, open_end: bool, resume: bool) -> Vec<Pass> {
        let tail = [
            Pass::Contacts,
            Pass::Bonds,
            Pass::Gather,
            Pass::Mesh,
            Pass::MeshLoad,
            Pass::Kick,
            Pass::KickStructures,
            Pass::EndOfStep,
        ];
        let opening = [Pass::KickDrift];
        let mut passes = Vec::new();
        if self.reference_due.get() {
            passes.push(Pass::SetReference);
        }
        for s in 0..full {
            if !(resume && s == 0) {
                passes.extend(opening);
            }
            passes.extend(tail);
        }
        if open_end {
            passes.extend(opening);
        }
        passes.retain(|&p| self.items(p) > 0);
        passes
    }

    /// The items pass `p` runs over.
    fn items(&self, p: Pass) -> u32 {
        let z = self.sizes;
        let with_mesh = z.structures > 0;
        match p {
            Pass::KickDrift | Pass::Gather | Pass::CrushFlag | Pass::SetReference | Pass::Held | Pass::Summarise => {
                z.particles
            }
            Pass::Contacts => z.contacts,
            Pass::Bonds => z.bonds,
            Pass::Mesh => z.candidates,
            // The closing half kick, with the structures' loads where the world has structures.
            Pass::Kick => z.particles * !with_mesh as u32,
            Pass::KickStructures => z.particles * with_mesh as u32,
            Pass::MeshLoad => z.structures,
            Pass::EndOfStep | Pass::HeldTotal | Pass::SummaryTotal | Pass::CrushAway => 1,
        }
    }

    /// Records pass `p` over its items (none when it has none).
    fn dispatch(&self, pass: &mut wgpu::ComputePass, p: Pass) {
        let items = self.items(p);
        if items == 0 {
            return;
        }
        pass.set_pipeline(&self.pipelines[p as usize]);
        match p {
            Pass::EndOfStep | Pass::HeldTotal | Pass::SummaryTotal => pass.dispatch_workgroups(1, 1, 1),
            Pass::MeshLoad => pass.dispatch_workgroups(items, 1, 1),
            _ => {
                let (x, y) = groups(items as u64, WORKGROUP as u64);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
    }

    /// Records the listed passes and submits them, in one submission.
    fn run_passes(&self, passes: &[Pass]) {
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, self.bind_group.as_ref(), &[]);
            passes.iter().for_each(|&p| self.dispatch(&mut pass, p));
        }
        self.gpu.queue.submit([encoder.finish()]);
    }

    /// The energy the free elements of the device's state hold (energy.wgsl `held`), and the
    /// ledger, which goes into `world`: 80 bytes come down.
    fn energy_on_device(&self, world: &mut World) -> Result<EnergyState, StepperError> {
        self.run_passes(&[Pass::Held, Pass::HeldTotal]);
        let got = self.read_ranges(&[(&self.buffers[Slot::Ledger as usize], 0, 8 * (BOOKED + 3))])?;
        let v: Vec<f64> = bytemuck::pod_collect_to_vec(&got[0]);
        write_back(world, Slot::Ledger, &got[0][..8 * BOOKED]);
        Ok(EnergyState { kinetic: v[BOOKED], elastic: v[BOOKED + 1], potential: v[BOOKED + 2] })
    }

    /// What the guards and the recorders' extremes read of the device's state (guards.wgsl):
    /// 112 bytes come down.
    fn summary_on_device(&self, world: &World) -> Result<StateSummary, StepperError> {
        self.run_passes(&[Pass::Summarise, Pass::SummaryTotal]);
        let at = 8 * BOOKED * (2 + world.particles.len().div_ceil(WORKGROUP as usize));
        let got = self.read_ranges(&[(&self.buffers[Slot::Ledger as usize], at as u64, 8 * SUMMARY)])?;
        let v: Vec<f64> = bytemuck::pod_collect_to_vec(&got[0]);
        let slot = |x: f64| (x != u32::MAX as f64).then_some(x as usize);
        Ok(StateSummary {
            all_finite: v[0] == 1.0,
            worst_overlap: v[1],
            lower: Vec3::new(v[2], v[3], v[4]),
            upper: Vec3::new(v[5], v[6], v[7]),
            kinetic: v[8],
            free_mass: v[9],
            extremes: MotionExtremes {
                fastest: slot(v[11]).map(|i| (v[10], i)),
                highest: slot(v[13]).map(|i| (v[12], i)),
            },
        })
    }

    /// Crushes the elements due away on the device (crush.wgsl), once the step's failed bonds
    /// have joined the contact list, and books its log on the host as World::crush_away does
    /// (the bonds it broke, at the step's start time, then the elements), where the device has
    /// booked the energy they held and changed their state: only the control block and the log
    /// come back.
    fn crush_on_device(&mut self, world: &mut World, step_start: f64) -> Result<(), StepperError> {
        let records = loop {
            let queue = &self.gpu.queue;
            queue.write_buffer(&self.buffers[Slot::Control as usize], 0, bytemuck::bytes_of(&Control::default()));
            self.count(std::mem::size_of::<Control>() as u64, 0);
            let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, self.bind_group.as_ref(), &[]);
                self.dispatch(&mut pass, Pass::CrushFlag);
                self.dispatch(&mut pass, Pass::CrushAway);
            }
            queue.submit([encoder.finish()]);
            let got = self.read_ranges(&[(&self.buffers[Slot::Control as usize], 0, Control::OUTCOME)])?;
            let outcome: Control = bytemuck::pod_read_unaligned(&got[0]);
            if outcome.halt != HALT_LOG_FULL {
                break outcome.failures;
            }
            // Nothing changed: the log doubles (its records need not be kept) and the
            // crushing runs again.
            let capacity = 2 * self.failure_capacity;
            self.reserve(Slot::Failures, (capacity * FAILURE_FIELDS * 8) as u64, 0)?;
            let at = std::mem::offset_of!(Params, failure_capacity) as u64;
            self.gpu.queue.write_buffer(
                &self.buffers[Slot::Params as usize],
                at,
                bytemuck::bytes_of(&(capacity as f64)),
            );
            self.count(8, 0);
            self.failure_capacity = capacity;
        };
        let got = self.read(&[(Slot::Failures, records as usize * FAILURE_FIELDS * 8)])?;
        let log: Vec<f64> = bytemuck::pod_collect_to_vec(&got[0]);
        let step_end = std::mem::replace(&mut world.time, step_start);
        let mut booked = Ok(());
        for r in log.chunks(FAILURE_FIELDS) {
            match r[2] {
                CRUSHED_BOND => world.book_bond_crushed(r[0] as usize, Vec3::new(r[5], r[6], r[7])),
                ELEMENT_GONE => world.book_crushed_away(r[0] as usize),
                other => {
                    booked = Err(device_error(format!("the crushing's log holds a record of kind {other}")));
                    break;
                }
            }
        }
        world.time = step_end;
        booked
    }

    /// The guards World::step runs at every `guard_every`-th step: when lazy, on the device's
    /// summary of the state; on the host where that says one would trip (and when not lazy),
    /// so that the error names the element as the CPU's does.
    fn check_guards(&mut self, world: &mut World) -> Result<(), StepperError> {
        if self.lazy {
            let s = self.summary_on_device(world)?;
            self.summary = Some((stamp(world), s));
            if world.guards_pass(&s) {
                return Ok(());
            }
        }
        self.download_all(world)?;
        self.stale = false;
        world.check_guards()?;
        Ok(())
    }

    /// The failures of the step that just ended, in bond order, as the CPU's bond pass logs
    /// them; returns their pairs, which join the contact list in that order.
    fn take_failures(&self, world: &mut World, count: u32) -> Result<Vec<(u32, u32)>, StepperError> {
        let count = count as usize;
        if count > self.failure_capacity {
            return Err(device_error(format!(
                "{count} bonds failed in one step, more than the {} the failure log holds",
                self.failure_capacity
            )));
        }
        let got = self.read(&[(Slot::Failures, count * FAILURE_FIELDS * 8)])?;
        let records: Vec<f64> = bytemuck::pod_collect_to_vec(&got[0]);
        let mut records: Vec<&[f64]> = records.chunks(FAILURE_FIELDS).collect();
        records.sort_by_key(|r| r[0] as usize);
        let mut pairs = Vec::with_capacity(records.len());
        for r in records {
            let k = r[0] as usize;
            let (a, b) = (world.bonds.a[k], world.bonds.b[k]);
            let mode = match r[2] as u32 {
                1 => BreakMode::Tensile,
                2 => BreakMode::Shear,
                _ => BreakMode::Crushing,
            };
            // The device cleared the flag too: the host's copy stays current for list rebuilds.
            world.bonds.intact[k] = false;
            world.bonds.intact_count -= 1;
            world.broken += 1;
            pairs.push((a, b));
            let labels = (world.particles.labels[a as usize], world.particles.labels[b as usize]);
            world.breaks.push(BondBreak {
                time: r[1],
                labels,
                position: Vec3::new(r[5], r[6], r[7]),
                mode,
                normal_stress: r[3],
                shear_stress: r[4],
            });
        }
        Ok(pairs)
    }
}

/// The steps of the next batch: how many whole steps, whether it ends after the opening of
/// one more (a structure is due a new candidate search then), and each structure's position
/// and velocity at every step it records, as [`icetank_core::structures::Motion::advanced`]
/// gives them on the host.
struct Plan {
    full: u64,
    open_end: bool,
    /// By structure, then by step of the batch.
    motion: Vec<Vec<[f64; 6]>>,
}

fn plan(world: &World, most: u64, resume: bool) -> Plan {
    let dt = world.params.dt;
    let half_skin = 0.5 * world.neighbours.skin;
    let mut motion = vec![Vec::new(); world.structures.len()];
    let mut poses: Vec<(Vec3, Vec3)> = world.structures.iter().map(|s| (s.position, s.velocity)).collect();
    let mut t = world.time;
    let mut full = 0;
    while full < most {
        // A resumed step's structures have moved already.
        if !(resume && full == 0) {
            for (s, pose) in world.structures.iter().zip(poses.iter_mut()) {
                *pose = s.motion.advanced(pose.0, t, dt);
            }
            let due = world
                .structures
                .iter()
                .zip(&poses)
                .any(|(s, pose)| s.candidates.built_at.is_none_or(|at| at.distance(pose.0) > half_skin));
            if due {
                for (m, pose) in motion.iter_mut().zip(&poses) {
                    m.push(pose_floats(pose));
                }
                return Plan { full, open_end: true, motion };
            }
        }
        for (m, pose) in motion.iter_mut().zip(&poses) {
            m.push(pose_floats(pose));
        }
        t += dt;
        full += 1;
    }
    Plan { full, open_end: false, motion }
}

fn pose_floats((position, velocity): &(Vec3, Vec3)) -> [f64; 6] {
    [position.x, position.y, position.z, velocity.x, velocity.y, velocity.z]
}

/// Floats per structure in mesh_motion: the accumulated and the last load (7 each), then a
/// position and velocity for each slot of the ring.
fn motion_stride() -> usize {
    14 + 6 * MOTION_RING
}

impl Stepper for GpuStepper {
    fn backend(&self) -> &'static str {
        "gpu"
    }

    fn device(&self) -> String {
        self.gpu.adapter.to_string()
    }

    fn advance(&mut self, world: &mut World, steps: u64, loads_out: &mut [LoadSums]) -> Result<(), StepperError> {
        let began = self.clock();
        let parts = self.profiler.borrow().as_ref().map_or(0.0, Profiler::parts);
        if !world.is_prepared() {
            world.prepare();
            self.resident = None;
        }
        if self.resident != Some(stamp(world)) {
            let t = self.clock();
            self.upload(world)?;
            self.book(Part::Upload, t);
            self.stale = false;
        }
        self.resident = None;
        let mut last: Vec<[f64; 14]> = Vec::new();
        // The caller's sums go up with every batch and the GPU adds each step's load to them in
        // step order: the result does not depend on where batches or calls end.
        let mut sums: Vec<[f64; 7]> = (0..world.structures.len())
            .map(|s| {
                let l = loads_out.get(s).copied().unwrap_or_default();
                [l.force.x, l.force.y, l.force.z, l.moment.x, l.moment.y, l.moment.z, l.contacts]
            })
            .collect();
        let mut done = 0;
        // The current step has had its opening (drift, structure motion) but not its forces.
        let mut resume = false;
        let guard_every = world.params.guard_every.max(1);
        while done < steps {
            // A batch ends at the next step the guards run at, as World::step runs them.
            let to_guard = guard_every - world.steps % guard_every;
            let plan = plan(world, (steps - done).min(self.batch).min(to_guard), resume);
            let (control, loads) = self.run_batch(world.steps, &plan, resume, &sums)?;
            let completed = control.step as u64;
            if completed < plan.full {
                self.batch = (2 * completed).clamp(SHORTEST_BATCH, BATCH);
            } else if plan.full == self.batch {
                self.batch = (2 * self.batch).min(BATCH);
            }
            // Host-side structures follow the steps that ran (the resumed one moved already).
            // The last step's start time is what its crushing records carry.
            let mut last_start = world.time;
            for k in 0..completed {
                if !(resume && k == 0) {
                    let t = world.time;
                    world.structures.iter_mut().for_each(|s| s.advance(t, world.params.dt));
                }
                last_start = world.time;
                world.time += world.params.dt;
            }
            world.steps += completed;
            done += completed;
            for (sum, l) in sums.iter_mut().zip(&loads) {
                sum.copy_from_slice(&l[..7]);
            }
            if completed > 0 {
                last = loads;
            }
            // A stop after a step's opening (its drift): that step's structures move now, and
            // the next batch resumes it from its forces.
            let rebuild = control.halt == HALT_REBUILD || control.halt == HALT_SUSPECT;
            resume = rebuild || (control.halt == 0 && plan.open_end);
            if resume {
                let t = world.time;
                world.structures.iter_mut().for_each(|s| s.advance(t, world.params.dt));
            }
            if completed > 0 {
                self.stale = true;
            }
            let t = self.clock();
            let reordering = self.profiler.borrow().as_ref().map_or(0.0, |p| p.seconds(Part::Reorders));
            let part = match control.halt {
                0 if !plan.open_end => None,
                // A structure is due a candidate search, on the device (only the lists' sizes
                // come down), or on the host when it builds every list.
                0 if !self.host_lists => {
                    self.find_candidates(world)?;
                    Some(Part::Searches)
                }
                0 => {
                    self.download(world, &[Slot::State, Slot::MeshDyn])?;
                    world.update_candidates();
                    self.upload_slots(world, &MESH)?;
                    Some(Part::Searches)
                }
                // New lists and candidates, built on the device (its buffers renumbered first
                // when the rebuild reorders).
                HALT_REBUILD if !self.host_lists => {
                    self.rebuild_on_device(world)?;
                    Some(Part::Rebuilds)
                }
                // A state that may have blown up is checked (World::rebuild_neighbours): the
                // host does that, with the whole state.
                HALT_REBUILD | HALT_SUSPECT => {
                    self.download_all(world)?;
                    world.rebuild_neighbours()?;
                    world.update_candidates();
                    self.upload(world)?;
                    self.stale = false;
                    Some(Part::RebuildsOnHost)
                }
                // Bonds failed and no element is to be crushed away: their pairs join the
                // contact list, and only the contact list moves.
                HALT_EVENT if control.pending & PENDING_CRUSH == 0 => {
                    let pairs = self.take_failures(world, control.failures)?;
                    self.append_contacts(world, &pairs)?;
                    Some(Part::Failures)
                }
                // Elements are to be crushed away (and bonds may have failed): the failures'
                // pairs join the contact list first, as World::step pushes them before it
                // crushes.
                HALT_EVENT => {
                    let pairs = self.take_failures(world, control.failures)?;
                    if !pairs.is_empty() {
                        self.append_contacts(world, &pairs)?;
                    }
                    self.crush_on_device(world, last_start)?;
                    Some(Part::Crushing)
                }
                HALT_UNLISTED => {
                    let what = "an element touched a tank plane it holds no springs for: the plane list \
                                (plane_list.wgsl) missed it, a defect";
                    return Err(device_error(what));
                }
                other => return Err(device_error(format!("the control block reads halt = {other}"))),
            };
            if let (Some(t), Some(part), Some(p)) = (t, part, self.profiler.borrow_mut().as_mut()) {
                // A reorder inside a rebuild is booked on its own.
                let reordering = p.seconds(Part::Reorders) - reordering;
                p.add(part, t.elapsed().as_secs_f64() - reordering);
            }
            if completed > 0 && world.steps.is_multiple_of(guard_every) {
                let t = self.clock();
                self.check_guards(world)?;
                self.book(Part::Guards, t);
            }
        }
        if !self.lazy && self.stale {
            let t = self.clock();
            self.download_all(world)?;
            self.book(Part::Downloads, t);
            self.stale = false;
        }
        for (out, l) in loads_out.iter_mut().zip(&sums) {
            *out = LoadSums { force: Vec3::new(l[0], l[1], l[2]), moment: Vec3::new(l[3], l[4], l[5]), contacts: l[6] };
        }
        for (s, l) in world.structures.iter_mut().zip(&last) {
            s.load = StructureLoad {
                force: Vec3::new(l[7], l[8], l[9]),
                moment: Vec3::new(l[10], l[11], l[12]),
                contacts: l[13] as u32,
            };
        }
        self.resident = Some(stamp(world));
        if let (Some(t), Some(p)) = (began, self.profiler.borrow_mut().as_mut()) {
            p.book_advance(t, parts);
        }
        Ok(())
    }

    fn set_lazy(&mut self, lazy: bool) {
        self.lazy = lazy;
    }

    fn sync(&mut self, world: &mut World) -> Result<(), StepperError> {
        if self.stale && self.resident == Some(stamp(world)) {
            let t = self.clock();
            self.download_all(world)?;
            self.book(Part::Downloads, t);
            self.stale = false;
            // The world's contact list is the device's now, and so is its length: the device
            // still holds this world, and the next advance takes nothing up.
            self.resident = Some(stamp(world));
        }
        Ok(())
    }

    fn motion_extremes(&mut self, world: &mut World) -> Result<MotionExtremes, StepperError> {
        if self.resident != Some(stamp(world)) {
            return Ok(world.motion_extremes());
        }
        match self.summary {
            Some((at, s)) if at == stamp(world) => Ok(s.extremes),
            _ => {
                let t = self.clock();
                let extremes = self.summary_on_device(world)?.extremes;
                self.book(Part::Downloads, t);
                Ok(extremes)
            }
        }
    }

    fn energy_state(&mut self, world: &mut World) -> Result<EnergyState, StepperError> {
        // The device sums what it holds; the rest of the world stays as old as it was.
        if self.resident == Some(stamp(world)) {
            let t = self.clock();
            let energy = self.energy_on_device(world);
            self.book(Part::Energy, t);
            return energy;
        }
        Ok(world.energy_state())
    }

    fn reload(&mut self) {
        self.resident = None;
    }

    fn transferred(&self) -> Option<(u64, u64)> {
        let t = self.traffic.get();
        Some((t.uploaded, t.downloaded))
    }

    fn device_memory(&self) -> Option<(u64, u64)> {
        self.memory_held().map(|m| (m.allocated, m.reserved))
    }

    fn set_profiling(&mut self, profiling: Profiling) -> bool {
        let kernels = profiling == Profiling::Kernels;
        *self.profiler.get_mut() =
            (profiling != Profiling::Off).then(|| Profiler::new(&self.gpu, PASSES.len(), kernels));
        profiling != Profiling::Off
    }

    fn profile(&self) -> Option<Profile> {
        let names: Vec<&str> = PASSES.iter().map(|p| p.2).collect();
        self.profiler.borrow().as_ref().map(|p| p.report(&names))
    }
}

/// The step's buffers the plane list binds (plane_list.rs): the positions, the properties,
/// the springs.
fn plane_list_buffers(buffers: &[wgpu::Buffer]) -> [&wgpu::Buffer; 3] {
    [Slot::State, Slot::Props, Slot::PlaneSprings].map(|k| &buffers[k as usize])
}

/// The step's buffers the candidate finder binds (candidates.rs).
fn finder_buffers(buffers: &[wgpu::Buffer]) -> candidates::StepBuffers<'_> {
    let b = |k: Slot| &buffers[k as usize];
    candidates::StepBuffers {
        bound: [b(Slot::State), b(Slot::Props), b(Slot::MeshTopo), b(Slot::MeshGeom), b(Slot::MeshDyn)],
    }
}

/// What the list builder needs of the world (Neighbours::rebuild's cells: 2 r_max + skin).
fn grid_of(world: &World) -> Grid {
    let r_max = world.particles.radii.iter().cloned().fold(0.0, f64::max);
    let skin = world.neighbours.skin;
    Grid { elements: world.particles.len(), skin, cell: 2.0 * r_max + skin }
}

/// Why a world of `elements` does not run on the adapter `adapter`: its buffer `name` of
/// `bytes` is more than the `limit` one buffer may bind there. With the elements that would fit,
/// since the buffers grow in proportion to the elements.
pub fn too_large(adapter: &str, name: &str, bytes: u64, limit: u64, elements: usize) -> String {
    let fits = (elements as f64 * limit as f64 / bytes as f64).floor();
    format!(
        "the case is too large for {adapter}: its {name} buffer takes {:.0} MB, and one buffer may bind at most {:.0} \
         MB there (splitting the state across buffers is not done); about {fits:.0} elements fit, the case has \
         {elements}: make the ice coarser (fewer ice.layers, a larger ice.radius, a smaller preset; fewer \
         --particles for bench) or run on the CPU (--backend cpu)",
        bytes as f64 / 1e6,
        limit as f64 / 1e6,
    )
}

/// The room a new buffer of `slot` of `size` bytes gets to grow into: a quarter more for the
/// lists that grow between full uploads (contacts, structure candidates), none for the rest.
fn growth_room(slot: Slot, size: u64) -> u64 {
    if CONTACT_LIST.contains(&slot) || MESH.contains(&slot) { size / 4 / 16 * 16 } else { 0 }
}

/// Failure records the log holds for one step: one bond in 64, and never fewer than 1024. A
/// step breaks the few bonds where a crack runs (#202 at the smoke preset, 555 bonds in all,
/// at most 9 in one step); a step that breaks more than the log holds is a blown-up state,
/// and an error.
fn failure_capacity(world: &World) -> usize {
    (world.bonds.len() / 64).max(1024)
}

/// Whether any element carries an applied load (the calibration's tip and patch loads): the
/// External buffer holds them only then.
fn has_applied(world: &World) -> bool {
    world.particles.external_forces.iter().any(|f| *f != Vec3::ZERO)
}

fn slot_of(k: usize) -> Slot {
    use Slot::*;
    [
        Params,
        Control,
        Clock,
        State,
        Load,
        External,
        Props,
        Kinds,
        Reference,
        BondPairs,
        BondAxial,
        BondShear,
        BondBend,
        BondIntact,
        BondForce,
        BondTorque,
        Failures,
        BondIncStart,
        BondInc,
        ContactPairs,
        ContactHist,
        ContactOut,
        ContactIncStart,
        ContactInc,
        PlaneSprings,
        MeshTopo,
        MeshGeom,
        MeshDyn,
        MeshMotion,
        ContactEnergy,
        BondEnergy,
        Ledger,
    ][k]
}

/// An element's kind as common.wgsl numbers it (FREE, CLAMPED, PRESCRIBED, CRUSHED).
fn kind(k: ParticleKind) -> u32 {
    match k {
        ParticleKind::Free => 0,
        ParticleKind::Clamped => 1,
        ParticleKind::Prescribed => 2,
        ParticleKind::Crushed => 3,
    }
}

/// Buffer sizes are multiples of 16 bytes, and never zero (an empty array still binds).
fn padded(d: &[u8]) -> u64 {
    padded_len(d.len()).max(16)
}

/// Bytes the buffer of `slot` needs: its data, or for the energy bookings of contacts and
/// bonds, which each step writes before it reads them (they are sized, never written from the
/// host), what the steps write into them.
fn buffer_size(world: &World, slot: Slot, data: &[u8]) -> u64 {
    let floats = match slot {
        Slot::ContactEnergy => 3 * world.neighbours.contacts.len(),
        Slot::BondEnergy => world.bonds.len(),
        _ => return padded(data),
    };
    padded_len(8 * floats).max(16)
}

fn padded_len(len: usize) -> u64 {
    (len as u64).div_ceil(16) * 16
}

fn reals(v: impl IntoIterator<Item = f64>) -> Vec<u8> {
    bytemuck::cast_slice(&v.into_iter().collect::<Vec<f64>>()).to_vec()
}

fn words(v: impl IntoIterator<Item = u32>) -> Vec<u8> {
    bytemuck::cast_slice(&v.into_iter().collect::<Vec<u32>>()).to_vec()
}

fn flat(v: &[Vec3]) -> impl Iterator<Item = f64> + '_ {
    v.iter().flat_map(|x| x.to_array())
}

fn sizes_of(world: &World) -> Sizes {
    Sizes {
        particles: world.particles.len() as u32,
        bonds: world.bonds.len() as u32,
        contacts: world.neighbours.contacts.len() as u32,
        structures: world.structures.len() as u32,
        candidates: world.structures.iter().map(|s| s.candidates.active.len() as u32).sum(),
        // What the device holds, which a whole upload finds (plane_blocks).
        plane_blocks: 0,
    }
}

/// The plane blocks a whole upload gives the world's elements ([`blocks_of`]), found from the
/// positions the device's Verlet-list trigger measures from: the reference positions, or the
/// positions where the world has none yet.
fn plane_blocks(world: &World) -> (Vec<Option<u32>>, u32) {
    let reference = &world.neighbours.reference;
    let at = if reference.len() == world.particles.len() { reference } else { &world.particles.positions };
    blocks_of(world, at, world.neighbours.skin)
}

/// Bytes of a dynamic buffer that hold the world's state (the buffers are padded beyond).
fn live_len(world: &World, sizes: &Sizes, slot: Slot) -> usize {
    let (n, f) = (world.particles.len(), 8);
    let (nb, nc, np) = (world.bonds.len(), world.neighbours.contacts.len(), world.planes.len());
    match slot {
        Slot::State => 9 * n * f,
        Slot::Load => 6 * n * f,
        Slot::BondAxial => 2 * nb * f,
        Slot::BondShear | Slot::BondBend | Slot::BondForce | Slot::BondTorque => 3 * nb * f,
        Slot::BondIntact => nb * 4,
        Slot::ContactHist => 4 * nc * f,
        Slot::ContactOut => 6 * nc * f,
        Slot::PlaneSprings => (n + 3 * np * sizes.plane_blocks as usize) * f,
        Slot::MeshDyn => {
            world.structures.iter().map(|s| (MESH_HISTORY + MESH_OUTPUT) * s.candidates.active.len()).sum::<usize>() * f
        }
        Slot::Ledger => 7 * f,
        Slot::Reference => 3 * n * f,
        other => unreachable!("{other:?} is not written by the steps"),
    }
}

/// Puts one dynamic buffer, read back from the device, into `world`.
fn write_back(world: &mut World, slot: Slot, bytes: &[u8]) {
    let v: Vec<f64> = if slot == Slot::BondIntact { Vec::new() } else { bytemuck::pod_collect_to_vec(bytes) };
    let vec3 = |v: &[f64], i: usize| Vec3::new(v[i], v[i + 1], v[i + 2]);
    let p = &mut world.particles;
    match slot {
        Slot::State => {
            for i in 0..p.len() {
                p.positions[i] = vec3(&v, 9 * i);
                p.velocities[i] = vec3(&v, 9 * i + 3);
                p.angular_velocities[i] = vec3(&v, 9 * i + 6);
            }
        }
        Slot::Load => {
            for i in 0..p.len() {
                p.forces[i] = vec3(&v, 6 * i);
                p.torques[i] = vec3(&v, 6 * i + 3);
            }
        }
        Slot::BondShear => {
            for k in 0..world.bonds.len() {
                let s = BondState { shear_force: vec3(&v, 3 * k), ..world.bonds.states.get(k) };
                world.bonds.states.set(k, s);
            }
        }
        // The rest lengths beside the twisting moments do not change.
        Slot::BondAxial => {
            for k in 0..world.bonds.len() {
                let s = BondState { twist_moment: v[2 * k + 1], ..world.bonds.states.get(k) };
                world.bonds.states.set(k, s);
            }
        }
        Slot::BondBend => {
            for k in 0..world.bonds.len() {
                let s = BondState { bend_moment: vec3(&v, 3 * k), ..world.bonds.states.get(k) };
                world.bonds.states.set(k, s);
            }
        }
        Slot::BondIntact => {
            let intact: Vec<u32> = bytemuck::pod_collect_to_vec(bytes);
            for (b, &ok) in world.bonds.intact.iter_mut().zip(&intact) {
                *b = ok != 0;
            }
        }
        Slot::BondForce => {
            for (k, o) in world.bonds.outputs.iter_mut().enumerate() {
                o.force_on_a = vec3(&v, 3 * k);
            }
        }
        Slot::BondTorque => {
            for (k, o) in world.bonds.outputs.iter_mut().enumerate() {
                o.torque_on_a = vec3(&v, 3 * k);
            }
        }
        Slot::ContactHist => {
            let c = &mut world.neighbours.contacts;
            for k in 0..c.len() {
                c.springs[k] = vec3(&v, 4 * k);
                c.crushed[k] = v[4 * k + 3];
            }
        }
        Slot::ContactOut => {
            for (k, o) in world.neighbours.contacts.outputs.iter_mut().enumerate() {
                *o = BondOutput { force_on_a: vec3(&v, 6 * k), torque_on_a: vec3(&v, 6 * k + 3) };
            }
        }
        Slot::PlaneSprings => {
            let (n, np) = (p.len(), world.planes.len());
            world.plane_springs.clear();
            world.plane_springs.resize(n * np, Vec3::ZERO);
            for i in 0..n {
                if v[i] >= 0.0 {
                    let block = n + 3 * np * v[i] as usize;
                    for k in 0..np {
                        world.plane_springs[i * np + k] = vec3(&v, block + 3 * k);
                    }
                }
            }
        }
        Slot::MeshDyn => {
            let mut at = 0;
            for s in &mut world.structures {
                let a = s.candidates.active.len();
                let (hist, out) = (&v[at..at + MESH_HISTORY * a], &v[at + MESH_HISTORY * a..]);
                at += (MESH_HISTORY + MESH_OUTPUT) * a;
                for k in 0..a {
                    s.candidates.springs[k] = vec3(hist, MESH_HISTORY * k);
                    s.candidates.crushed[k] = hist[MESH_HISTORY * k + 3];
                    let o = &out[MESH_OUTPUT * k..MESH_OUTPUT * (k + 1)];
                    s.outputs[k] = MeshForce {
                        force: vec3(o, 0),
                        torque: vec3(o, 3),
                        moment_on_structure: vec3(o, 6),
                        normal_force: o[9],
                        in_contact: o[10] != 0.0,
                        panel: o[11] as u32,
                        stored: o[12],
                        damped: o[13],
                        slid: o[14],
                        crushing: o[15],
                    };
                }
                if let Some(panels) = s.panel_forces.as_mut() {
                    panels.iter_mut().for_each(|p| *p = 0.0);
                    for o in s.outputs.iter().filter(|o| o.in_contact) {
                        panels[o.panel as usize] += o.normal_force;
                    }
                }
            }
        }
        Slot::Reference => {
            world.neighbours.reference = (0..p.len()).map(|i| vec3(&v, 3 * i)).collect();
        }
        Slot::Ledger => {
            world.energy = EnergyLedger {
                work: v[0],
                bond_damping: v[1],
                contact_damping: v[2],
                friction: v[3],
                drag: v[4],
                fracture: v[5],
                crushing: v[6],
            };
        }
        other => unreachable!("{other:?} is not written by the steps"),
    }
}

/// The bytes of every buffer, in slot order.
fn upload_data(world: &World, failure_capacity: usize) -> Vec<Vec<u8>> {
    let all: Vec<Slot> = (0..SLOTS).map(slot_of).collect();
    slot_data(world, &all, failure_capacity, has_applied(world))
}

/// The bytes of the listed buffers; `applied`: whether the External buffer holds the applied
/// loads (has_applied).
fn slot_data(world: &World, slots: &[Slot], failure_capacity: usize, applied: bool) -> Vec<Vec<u8>> {
    let p = &world.particles;
    let n = p.len();
    let b = &world.bonds;
    let c = &world.neighbours.contacts;
    let bp = &world.bond_parameters;
    let m = &world.material;
    let wp = &world.params;
    let shear_over_normal = 0.5 / (1.0 + bp.poisson);
    let water = world.water;
    let params = Params {
        dt: wp.dt,
        gravity: wp.gravity.to_array(),
        background_damping: wp.background_damping,
        n_particles: n as f64,
        n_bonds: b.len() as f64,
        n_contacts: c.len() as f64,
        n_planes: world.planes.len() as f64,
        failure_capacity: failure_capacity as f64,
        half_skin: 0.5 * world.neighbours.skin,
        bond_modulus: bp.modulus,
        bond_normal_strength: bp.normal_strength,
        bond_shear_strength: bp.shear_strength,
        bond_friction: bp.friction,
        bond_radius_multiplier: bp.radius_multiplier,
        bond_damping_ratio: bp.damping_ratio,
        bond_shear_over_normal: shear_over_normal,
        bond_shear_ratio: shear_over_normal.sqrt(),
        bond_twist_ratio: (1.0 / (1.0 + bp.poisson)).sqrt(),
        crushing_strength: m.crushing_strength.unwrap_or(f64::MAX),
        has_crushing: if m.crushing_strength.is_some() { 1.0 } else { 0.0 },
        contact_modulus_pi: m.modulus * PI,
        contact_poisson: m.poisson,
        contact_damping_ratio: damping_ratio_for_restitution(m.restitution),
        contact_friction: m.friction,
        has_water: if water.is_some() { 1.0 } else { 0.0 },
        water_level: water.map_or(0.0, |w| w.level),
        water_current: water.map_or([0.0; 3], |w| w.current.to_array()),
        water_weight: water.map_or(0.0, |w| w.density * GRAVITY),
        water_drag_h: water.map_or(0.0, |w| -0.5 * w.density * w.drag_horizontal),
        water_drag_v: water.map_or(0.0, |w| -0.5 * w.density * w.drag_vertical),
        water_drag_r: water.map_or(0.0, |w| -0.5 * w.drag_rotational * w.density),
        suspect_distance: 10.0 * p.radii.iter().cloned().fold(0.0, f64::max),
        has_applied: applied as u8 as f64,
    };
    let pair = |a: &[u32], b: &[u32]| words(a.iter().zip(b).flat_map(|(&x, &y)| [x, y]));
    let outputs =
        |o: &[BondOutput]| reals(o.iter().flat_map(|o| [o.force_on_a.to_array(), o.torque_on_a.to_array()]).flatten());
    let mesh = slots.iter().any(|k| MESH.contains(k)).then(|| mesh_buffers(world));
    let one = |slot: Slot| -> Vec<u8> {
        match slot {
            // The parameters, then the tank's planes (Params.planes in common.wgsl).
            Slot::Params => {
                let mut bytes = bytemuck::bytes_of(&params).to_vec();
                bytes.extend(reals(plane_floats(world)));
                bytes
            }
            Slot::Control => bytemuck::bytes_of(&Control::default()).to_vec(),
            Slot::Clock => reals([world.time, 0.0]),
            Slot::State => reals((0..n).flat_map(|i| {
                [p.positions[i].to_array(), p.velocities[i].to_array(), p.angular_velocities[i].to_array()]
                    .into_iter()
                    .flatten()
            })),
            Slot::Load => {
                reals((0..n).flat_map(|i| [p.forces[i].to_array(), p.torques[i].to_array()].into_iter().flatten()))
            }
            Slot::External if applied => reals(flat(&p.external_forces)),
            // No element carries an applied load: the kernels read none (has_applied).
            Slot::External => Vec::new(),
            Slot::Props => reals((0..n).flat_map(|i| [p.radii[i], p.masses[i], p.inertias[i], p.volumes[i]])),
            Slot::Kinds => words(p.kinds.iter().map(|&k| kind(k))),
            Slot::Reference => {
                if world.neighbours.reference.len() == n {
                    reals(flat(&world.neighbours.reference))
                } else {
                    reals(vec![f64::NAN; 3 * n])
                }
            }
            Slot::BondPairs => pair(&b.a, &b.b),
            Slot::BondAxial => {
                reals(b.rest_lengths.iter().zip(b.states.iter()).flat_map(|(&l, s)| [l, s.twist_moment]))
            }
            Slot::BondShear => reals(b.states.iter().flat_map(|s| s.shear_force.to_array())),
            Slot::BondBend => reals(b.states.iter().flat_map(|s| s.bend_moment.to_array())),
            Slot::BondIntact => words(b.intact.iter().map(|&ok| ok as u32)),
            Slot::BondForce => reals(b.outputs.iter().flat_map(|o| o.force_on_a.to_array())),
            Slot::BondTorque => reals(b.outputs.iter().flat_map(|o| o.torque_on_a.to_array())),
            Slot::Failures => vec![0u8; failure_capacity * FAILURE_FIELDS * 8],
            Slot::BondIncStart => words(world.bond_incidence.start.iter().copied()),
            Slot::BondInc => words(world.bond_incidence.entries.iter().copied()),
            Slot::ContactPairs => pair(&c.a, &c.b),
            Slot::ContactHist => {
                reals((0..c.len()).flat_map(|k| [c.springs[k].x, c.springs[k].y, c.springs[k].z, c.crushed[k]]))
            }
            Slot::ContactOut => outputs(&c.outputs),
            Slot::ContactIncStart => words(incidence_start(&c.incidence.start, n)),
            Slot::ContactInc => words(c.incidence.entries.iter().copied()),
            // The column of each element's block (−1 for none), then the blocks
            // (plane_list.wgsl).
            Slot::PlaneSprings => {
                let np = world.planes.len();
                let (blocks, _) = plane_blocks(world);
                let column = blocks.iter().map(|b| b.map_or(-1.0, |b| b as f64));
                let held = (0..n).filter(|&i| blocks[i].is_some());
                reals(column.chain(held.flat_map(|i| flat(&world.plane_springs[i * np..(i + 1) * np]))))
            }
            Slot::MeshTopo => mesh.as_ref().map_or_else(Vec::new, |m| m.0.clone()),
            Slot::MeshGeom => mesh.as_ref().map_or_else(Vec::new, |m| reals(m.1.iter().copied())),
            Slot::MeshDyn => mesh.as_ref().map_or_else(Vec::new, |m| reals(m.2.iter().copied())),
            Slot::MeshMotion => reals(vec![0.0; world.structures.len() * motion_stride()]),
            Slot::ContactEnergy | Slot::BondEnergy => Vec::new(),
            Slot::Ledger => {
                let e = world.energy;
                let sums = [e.work, e.bond_damping, e.contact_damping, e.friction, e.drag, e.fracture, e.crushing];
                // The energy held, the bookings' partials, the state summary and its partials.
                let groups = n.div_ceil(WORKGROUP as usize);
                let rest = (1 + groups) * BOOKED + (1 + groups) * SUMMARY;
                reals(sums.into_iter().chain(std::iter::repeat_n(0.0, rest)))
            }
        }
    };
    slots.iter().map(|&k| one(k)).collect()
}

/// Words of each structure's header in mesh_topo (HEADER in mesh_layout.wgsl).
const HEADER: usize = 16;
/// Where the candidate fields of a header start (H_ACTIVE in mesh_layout.wgsl).
const H_ACTIVE: usize = 6;

/// Words of mesh_topo before its candidate part: the structure count, the headers and the
/// meshes.
fn static_topo_words(world: &World) -> u64 {
    let meshes: usize = world
        .structures
        .iter()
        .map(|s| 6 * s.mesh.triangles.len() + s.mesh.edge_valence.len() + s.mesh.vertex_valence.len())
        .sum();
    (1 + HEADER * world.structures.len() + meshes) as u64
}

/// The candidate fields of each structure's header (H_ACTIVE to H_OUTPUT in
/// mesh_layout.wgsl) for candidate lists of `sizes`, laid one structure after another in the
/// candidate part of mesh_topo and in mesh_dyn.
fn candidate_headers(world: &World, sizes: &[ListSize]) -> Vec<[u32; 6]> {
    let mut topo = static_topo_words(world) as u32;
    let mut dynamic = 0;
    sizes
        .iter()
        .map(|z| {
            let h = [topo, z.active, topo + z.active, topo + 2 * z.active + 1, dynamic, dynamic + 4 * z.active];
            topo += z.words() as u32;
            dynamic += z.floats() as u32;
            h
        })
        .collect()
}

/// The sizes of the world's candidate lists.
fn list_sizes(world: &World) -> Vec<ListSize> {
    let size = |c: &Candidates| ListSize { active: c.active.len() as u32, triangles: c.triangles.len() as u32 };
    world.structures.iter().map(|s| size(&s.candidates)).collect()
}

/// The structures' meshes and candidates in the layout of mesh_layout.wgsl: a header per
/// structure of offsets, the meshes one structure after another, then their candidates.
fn mesh_buffers(world: &World) -> (Vec<u8>, Vec<f64>, Vec<f64>) {
    let ns = world.structures.len();
    let mut topo: Vec<u32> = vec![0; 1 + HEADER * ns];
    topo[0] = ns as u32;
    let (mut geom, mut dynamic) = (Vec::new(), Vec::new());
    for (si, s) in world.structures.iter().enumerate() {
        let m = &s.mesh;
        let h = &mut topo[1 + HEADER * si..1 + HEADER * (si + 1)];
        h[0] = geom.len() as u32;
        geom.extend(flat(&m.vertices));
        h[1] = geom.len() as u32;
        geom.extend(flat(&m.normals));
        h[15] = geom.len() as u32;
        geom.push(s.friction);
        h[12] = m.closed as u32;
        h[13] = (si * motion_stride() + 14) as u32;
        h[14] = (si * motion_stride()) as u32;
        let mut at = topo.len() as u32;
        let mut offsets = [0u32; 4];
        for (k, len) in
            [3 * m.triangles.len(), 3 * m.triangle_edges.len(), m.edge_valence.len(), m.vertex_valence.len()]
                .into_iter()
                .enumerate()
        {
            offsets[k] = at;
            at += len as u32;
        }
        topo[1 + HEADER * si + 2..1 + HEADER * si + H_ACTIVE].copy_from_slice(&offsets);
        topo.extend(m.triangles.iter().flatten());
        topo.extend(m.triangle_edges.iter().flatten());
        topo.extend(m.edge_valence.iter().map(|&v| v as u32));
        topo.extend(m.vertex_valence.iter().map(|&v| v as u32));
    }
    debug_assert_eq!(topo.len() as u64, static_topo_words(world));
    for (si, (s, h)) in world.structures.iter().zip(candidate_headers(world, &list_sizes(world))).enumerate() {
        let c = &s.candidates;
        topo[1 + HEADER * si + H_ACTIVE..1 + HEADER * si + H_ACTIVE + 6].copy_from_slice(&h);
        topo.extend(&c.active);
        if c.start.len() == c.active.len() + 1 {
            topo.extend(&c.start);
        } else {
            topo.extend(std::iter::repeat_n(0, c.active.len() + 1));
        }
        topo.extend(&c.triangles);
        for k in 0..c.active.len() {
            dynamic.extend([c.springs[k].x, c.springs[k].y, c.springs[k].z, c.crushed[k]]);
        }
        for k in 0..c.active.len() {
            let o = s.outputs.get(k).copied().unwrap_or_default();
            dynamic.extend(
                o.force.to_array().into_iter().chain(o.torque.to_array()).chain(o.moment_on_structure.to_array()),
            );
            dynamic.extend([o.normal_force, o.in_contact as u32 as f64, o.panel as f64]);
            // The energies each step writes afresh, and the structure's work.
            dynamic.extend([o.stored, o.damped, o.slid, o.crushing, 0.0]);
        }
    }
    (words(topo), geom, dynamic)
}

/// A contact incidence that has never been built (no contacts yet) is all zeros.
fn incidence_start(start: &[u32], n: usize) -> Vec<u32> {
    if start.len() == n + 1 { start.to_vec() } else { vec![0; n + 1] }
}

// The kernels' `Real` (common.wgsl) is the engine's: the buffers hold it as f64.
const _: fn(Real) -> f64 = |x| x;

//! The structures' triangle candidates found on the device: the passes of
//! `kernels/candidates.wgsl` and two prefix sums (`kernels/scan.wgsl`), which the stepper
//! records at a rebuild and when a structure has moved half the skin. The finder owns its
//! scratch buffers (the counts and the new lists while they are filled); the lists themselves
//! live in the step's structure buffers, which it binds beside them.

use crate::device::{Gpu, WORKGROUP, groups, scratch_buffer, storage_group, storage_layout};
use crate::lists::pipelines;
use crate::scan::Scan;
use crate::stepper::{MESH_HISTORY, MESH_OUTPUT};
use icetank_core::{Vec3, World};

/// Floats of the finder's parameters before the structures' (C_FIRST in candidates.wgsl) and
/// per structure (C_PER).
const FIRST: usize = 4;
const PER: usize = 16;
/// Floats per candidate of the structures' dynamic buffer: the history, then the output
/// (mesh_layout.wgsl).
const DYN_PER_CANDIDATE: u64 = (MESH_HISTORY + MESH_OUTPUT) as u64;

/// The step's buffers the finder binds: state, props, the meshes' topology, geometry and
/// dynamic state.
pub(crate) struct StepBuffers<'a> {
    pub bound: [&'a wgpu::Buffer; 5],
}

/// What one structure's new list holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct ListSize {
    pub active: u32,
    pub triangles: u32,
}

impl ListSize {
    /// Words of the list in the candidate part of the topology: elements, starts, triangles.
    pub fn words(self) -> u64 {
        2 * self.active as u64 + 1 + self.triangles as u64
    }

    /// Floats of the list's history and outputs in the dynamic buffer.
    pub fn floats(self) -> u64 {
        DYN_PER_CANDIDATE * self.active as u64
    }
}

/// Words and floats of new lists of `sizes`, all structures'.
fn lengths(sizes: &[ListSize]) -> (u64, u64) {
    (sizes.iter().map(|s| s.words()).sum(), sizes.iter().map(|s| s.floats()).sum())
}

struct Scratch {
    /// (structures, elements) the counts are sized for.
    shape: (usize, usize),
    params: wgpu::Buffer,
    triangle_start: wgpu::Buffer,
    active_start: wgpu::Buffer,
    block_sums: wgpu::Buffer,
    new_topo: wgpu::Buffer,
    new_dyn: wgpu::Buffer,
}

pub(crate) struct CandidateFinder {
    layout: wgpu::BindGroupLayout,
    /// count_candidates, fill_candidates.
    passes: Vec<wgpu::ComputePipeline>,
    scan: Scan,
    scratch: Option<Scratch>,
    group: Option<wgpu::BindGroup>,
    scan_groups: Vec<wgpu::BindGroup>,
}

impl CandidateFinder {
    /// Builds the kernels (inside the caller's validation scope).
    pub fn new(device: &wgpu::Device, scalar: &str) -> Self {
        let layout = storage_layout(device, 10, "candidates");
        let source = format!(
            "{scalar}\n{}\n{}\n{}",
            include_str!("kernels/mesh_layout.wgsl"),
            include_str!("kernels/geometry.wgsl"),
            include_str!("kernels/candidates.wgsl")
        );
        let passes = pipelines(device, &layout, source, "candidates", &["count_candidates", "fill_candidates"]);
        CandidateFinder {
            layout,
            passes,
            scan: Scan::new(device, scalar),
            scratch: None,
            group: None,
            scan_groups: Vec::new(),
        }
    }

    /// Bytes of the parameters of a search of `structures`.
    pub fn parameter_bytes(structures: usize) -> u64 {
        8 * (FIRST + PER * structures) as u64
    }

    /// Device memory of the scratch buffers for `structures` over `elements`, before the new
    /// lists (which take what the lists take in the step's buffers), bytes.
    pub fn scratch_bytes(structures: usize, elements: usize) -> u64 {
        if structures == 0 {
            return 0;
        }
        let counts = (structures * elements) as u64 + 1;
        Self::parameter_bytes(structures) + 4 * (2 * counts + Scan::block_words(counts))
    }

    /// Binds the step's buffers (after any of them changed) and sizes the scratch for the
    /// world's structures and elements, and for new lists of `topo_words` words and
    /// `dyn_floats` floats.
    fn bind(&mut self, gpu: &Gpu, shape: (usize, usize), lists: (u64, u64), step: &StepBuffers) {
        let device = &gpu.device;
        let (topo_bytes, dyn_bytes) = (4 * lists.0, 8 * lists.1);
        if self.scratch.as_ref().is_none_or(|s| s.shape != shape) {
            let counts = (shape.0 * shape.1) as u64 + 1;
            self.scratch = Some(Scratch {
                shape,
                params: scratch_buffer(device, "candidate parameters", Self::parameter_bytes(shape.0)),
                triangle_start: scratch_buffer(device, "candidate triangle starts", 4 * counts),
                active_start: scratch_buffer(device, "candidate starts", 4 * counts),
                block_sums: scratch_buffer(device, "candidate block sums", 4 * Scan::block_words(counts)),
                new_topo: scratch_buffer(device, "new candidates", 0),
                new_dyn: scratch_buffer(device, "new candidate history", 0),
            });
            self.group = None;
        }
        let s = self.scratch.as_mut().expect("sized above");
        // The lists get a quarter more room, so that growing a little does not make new
        // buffers each time.
        if s.new_topo.size() < topo_bytes {
            s.new_topo = scratch_buffer(device, "new candidates", topo_bytes + topo_bytes / 4);
            self.group = None;
        }
        if s.new_dyn.size() < dyn_bytes {
            s.new_dyn = scratch_buffer(device, "new candidate history", dyn_bytes + dyn_bytes / 4);
            self.group = None;
        }
        if self.group.is_none() {
            let s = self.scratch.as_ref().expect("sized above");
            let b = &step.bound;
            let all: [&wgpu::Buffer; 10] =
                [&s.params, b[0], b[1], b[2], b[3], b[4], &s.triangle_start, &s.active_start, &s.new_topo, &s.new_dyn];
            self.group = Some(storage_group(device, &self.layout, &all, "candidates"));
            self.scan_groups = [&s.triangle_start, &s.active_start]
                .into_iter()
                .map(|data| self.scan.group(device, data, &s.block_sums))
                .collect();
        }
    }

    /// Forgets the bind group: the step's buffers it binds were replaced.
    pub fn unbind(&mut self) {
        self.group = None;
    }

    fn scratch(&self) -> &Scratch {
        self.scratch.as_ref().expect("the finder is bound before it records")
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass, entry: usize, elements: usize) {
        pass.set_pipeline(&self.passes[entry]);
        pass.set_bind_group(0, self.group.as_ref(), &[]);
        let (x, y) = groups(elements as u64, WORKGROUP as u64);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// The parameters of a search of `world`'s structures that are `due` (their positions,
    /// the boxes of their meshes grown by the reach), with the offsets of new lists of
    /// `sizes` when they are known.
    fn parameters(world: &World, due: &[bool], sizes: &[ListSize]) -> Vec<f64> {
        let skin = world.neighbours.skin;
        let margin = 2.0 * skin;
        let r_max = world.particles.radii.iter().cloned().fold(0.0, f64::max);
        let reach = r_max + margin;
        let ns = world.structures.len();
        let mut p = vec![0.0; FIRST + PER * ns];
        p[..FIRST].copy_from_slice(&[world.particles.len() as f64, ns as f64, margin, reach]);
        let (mut topo, mut dynamic) = (0u64, 0u64);
        for (si, s) in world.structures.iter().enumerate() {
            let q = &mut p[FIRST + PER * si..FIRST + PER * (si + 1)];
            q[..3].copy_from_slice(&s.position.to_array());
            q[3] = due[si] as u32 as f64;
            // Every triangle's box, grown, lies in the mesh's box grown the same (rounding is
            // monotone), so an element outside it has no candidate.
            let corners = s.mesh.vertices.iter().map(|&v| v + s.position);
            let lo = corners.clone().fold(Vec3::INFINITY, Vec3::min) - Vec3::splat(reach);
            let hi = corners.fold(Vec3::NEG_INFINITY, Vec3::max) + Vec3::splat(reach);
            q[4..7].copy_from_slice(&lo.to_array());
            q[7..10].copy_from_slice(&hi.to_array());
            if let Some(&size) = sizes.get(si) {
                q[10] = size.active as f64;
                q[11] = size.triangles as f64;
                q[12] = topo as f64;
                q[13] = (topo + size.active as u64) as f64;
                q[14] = (topo + 2 * size.active as u64 + 1) as f64;
                q[15] = dynamic as f64;
                topo += size.words();
                dynamic += size.floats();
            }
        }
        p
    }

    /// Records the counts of a search: afterwards the starts hold, at `[s n]`, the candidates
    /// and triangles of the structures before s ([`CandidateFinder::totals`]).
    pub fn record_counts(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        world: &World,
        due: &[bool],
        step: &StepBuffers,
    ) {
        let shape = (world.structures.len(), world.particles.len());
        self.bind(gpu, shape, (0, 0), step);
        let s = self.scratch();
        gpu.queue.write_buffer(&s.params, 0, bytemuck::cast_slice(&Self::parameters(world, due, &[])));
        encoder.clear_buffer(&s.triangle_start, 0, None);
        encoder.clear_buffer(&s.active_start, 0, None);
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, 0, shape.1);
        self.scan.record(&mut pass, &self.scan_groups[0], &s.triangle_start);
        self.scan.record(&mut pass, &self.scan_groups[1], &s.active_start);
    }

    /// Where the counts' totals lie: for each structure s, the candidates and the triangles
    /// of the structures up to and including s, 4 bytes each (buffer, byte offset).
    pub fn totals(&self, structures: usize, elements: usize) -> Vec<(&wgpu::Buffer, u64)> {
        let s = self.scratch();
        (1..=structures as u64)
            .flat_map(|k| [(&s.active_start, 4 * k * elements as u64), (&s.triangle_start, 4 * k * elements as u64)])
            .collect()
    }

    /// Records the new lists of `sizes` into the finder's scratch, from the old lists.
    pub fn record_fill(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        world: &World,
        due: &[bool],
        sizes: &[ListSize],
        step: &StepBuffers,
    ) {
        let shape = (world.structures.len(), world.particles.len());
        self.bind(gpu, shape, lengths(sizes), step);
        let s = self.scratch();
        gpu.queue.write_buffer(&s.params, 0, bytemuck::cast_slice(&Self::parameters(world, due, sizes)));
        // A list with no candidate still has its one start, 0.
        encoder.clear_buffer(&s.new_topo, 0, None);
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, 1, shape.1);
    }

    /// The new lists: the candidate part of the topology and the dynamic state, with their
    /// lengths in bytes.
    pub fn new_lists(&self, sizes: &[ListSize]) -> [(&wgpu::Buffer, u64); 2] {
        let s = self.scratch();
        let (topo, dynamic) = lengths(sizes);
        [(&s.new_topo, 4 * topo), (&s.new_dyn, 8 * dynamic)]
    }
}

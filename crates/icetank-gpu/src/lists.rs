//! The contact list built on the device: the passes of `kernels/lists.wgsl` (the cell grid,
//! the binning, the pairs with their carried history, the incidence) and the prefix sums of
//! `kernels/scan.wgsl`, which the stepper records at a list rebuild, and the incidence alone
//! when failed bonds join the list. The builder owns its scratch buffers; the list itself lives
//! in the step's buffers, which it binds beside them.

use crate::device::{Gpu, WORKGROUP, groups, scratch_buffer, storage_group, storage_layout};
use crate::scan::Scan;

/// Floats of the builder's parameters (L_* in lists.wgsl).
const PARAMS: usize = 12;

/// The passes of lists.wgsl, in the order of [`PASSES`].
#[derive(Clone, Copy, Debug)]
enum Pass {
    Bounds,
    Grid,
    Bin,
    Scatter,
    CountPairs,
    FillPairs,
    CountIncidence,
    ScatterIncidence,
    SortIncidence,
}

const PASSES: [(Pass, &str); 9] = [
    (Pass::Bounds, "bounds_of_groups"),
    (Pass::Grid, "grid_setup"),
    (Pass::Bin, "bin"),
    (Pass::Scatter, "scatter"),
    (Pass::CountPairs, "count_pairs"),
    (Pass::FillPairs, "fill_pairs"),
    (Pass::CountIncidence, "count_incidence"),
    (Pass::ScatterIncidence, "scatter_incidence"),
    (Pass::SortIncidence, "sort_incidence"),
];

/// The step's buffers the builder binds, by binding (lists.wgsl): state, props, kinds, the
/// bonds and their incidence, the contact list and its incidence; then the two buffers the new
/// list is filled into (the contact energy and the contact output).
pub(crate) struct StepBuffers<'a> {
    pub bound: [&'a wgpu::Buffer; 11],
    pub new_pairs: &'a wgpu::Buffer,
    pub new_hist: &'a wgpu::Buffer,
}

/// What a rebuild needs to know of the world.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Grid {
    pub elements: usize,
    pub skin: f64,
    /// The smallest cell, m: 2 r_max + skin.
    pub cell: f64,
}

struct Scratch {
    elements: usize,
    params: wgpu::Buffer,
    bounds: wgpu::Buffer,
    cells: wgpu::Buffer,
    members: wgpu::Buffer,
    pair_start: wgpu::Buffer,
    inc_fill: wgpu::Buffer,
    block_sums: wgpu::Buffer,
}

pub(crate) struct ListBuilder {
    layout: wgpu::BindGroupLayout,
    passes: Vec<wgpu::ComputePipeline>,
    scan: Scan,
    scratch: Option<Scratch>,
    group: Option<wgpu::BindGroup>,
    /// The scan's bind groups: over the cells, the pair starts, the incidence ends.
    scan_groups: Vec<wgpu::BindGroup>,
}

/// Most cells the device's grid may have for `n` elements: the grid doubles its cells beyond
/// (any grid with cells of at least the reach finds the same pairs; the CPU's allows 8n).
fn cell_cap(n: usize) -> usize {
    2 * n + 4096
}

/// The pipelines of the `entries` of one kernel source, over one layout.
pub(crate) fn pipelines(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    source: String,
    label: &str,
    entries: &[&str],
) -> Vec<wgpu::ComputePipeline> {
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    entries
        .iter()
        .map(|entry| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        })
        .collect()
}

impl ListBuilder {
    /// Builds the kernels (inside the caller's validation scope).
    pub fn new(device: &wgpu::Device, scalar: &str) -> Self {
        let layout = storage_layout(device, 19, "lists");
        let entries: Vec<&str> = PASSES.iter().map(|p| p.1).collect();
        let source = format!("{scalar}\n{}", include_str!("kernels/lists.wgsl"));
        let passes = pipelines(device, &layout, source, "lists", &entries);
        let scan = Scan::new(device, scalar);
        for (k, (pass, _)) in PASSES.into_iter().enumerate() {
            assert_eq!(pass as usize, k, "PASSES lists the passes in their order");
        }
        ListBuilder { layout, passes, scan, scratch: None, group: None, scan_groups: Vec::new() }
    }

    /// Device memory of the scratch buffers for `n` elements, bytes.
    pub fn scratch_bytes(n: usize) -> u64 {
        let (x, y) = groups(n as u64, WORKGROUP as u64);
        let cells = cell_cap(n) as u64 + 1;
        let words = cells + n as u64 + (n as u64 + 1) + n as u64 + Scan::block_words(cells);
        8 * PARAMS as u64 + 48 * (x * y) as u64 + 4 * words
    }

    /// Binds the step's buffers (after any of them changed) and sizes the scratch for
    /// `elements`.
    pub fn bind(&mut self, gpu: &Gpu, elements: usize, step: StepBuffers) {
        let device = &gpu.device;
        if self.scratch.as_ref().is_none_or(|s| s.elements != elements) {
            let buffer = |label: &str, bytes: u64| scratch_buffer(device, label, bytes);
            let n = elements as u64;
            let (x, y) = groups(n, WORKGROUP as u64);
            let cells = cell_cap(elements) as u64 + 1;
            self.scratch = Some(Scratch {
                elements,
                params: buffer("list parameters", 8 * PARAMS as u64),
                bounds: buffer("bounds", 48 * (x * y) as u64),
                cells: buffer("cells", 4 * cells),
                members: buffer("members", 4 * n),
                pair_start: buffer("pair starts", 4 * (n + 1)),
                inc_fill: buffer("incidence ends", 4 * n),
                block_sums: buffer("block sums", 4 * Scan::block_words(cells)),
            });
        }
        let s = self.scratch.as_ref().expect("sized above");
        let b = &step.bound;
        let all: [&wgpu::Buffer; 19] = [
            &s.params,
            b[0],
            b[1],
            b[2],
            b[3],
            b[4],
            b[5],
            b[6],
            b[7],
            b[8],
            b[9],
            b[10],
            &s.bounds,
            &s.cells,
            &s.members,
            &s.pair_start,
            step.new_pairs,
            step.new_hist,
            &s.inc_fill,
        ];
        self.group = Some(storage_group(device, &self.layout, &all, "lists"));
        self.scan_groups = [&s.cells, &s.pair_start, &s.inc_fill]
            .into_iter()
            .map(|data| self.scan.group(device, data, &s.block_sums))
            .collect();
    }

    fn scratch(&self) -> &Scratch {
        self.scratch.as_ref().expect("the builder is bound before it records")
    }

    /// The parameters the host gives: `contacts` is the length of the list whose incidence
    /// the next recording builds.
    pub fn set_parameters(&self, gpu: &Gpu, grid: Grid, contacts: usize) {
        let p = [grid.elements as f64, grid.skin, grid.cell, cell_cap(grid.elements) as f64, contacts as f64];
        gpu.queue.write_buffer(&self.scratch().params, 0, bytemuck::cast_slice(&p));
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass, p: Pass, items: u64) {
        if items == 0 {
            return;
        }
        pass.set_pipeline(&self.passes[p as usize]);
        pass.set_bind_group(0, self.group.as_ref(), &[]);
        let (x, y) = match p {
            Pass::Grid => (1, 1),
            _ => groups(items, WORKGROUP as u64),
        };
        pass.dispatch_workgroups(x, y, 1);
    }

    /// The exclusive prefix sum of scratch buffer `which` (0 cells, 1 pair starts, 2 incidence
    /// ends), in place.
    fn scan(&self, pass: &mut wgpu::ComputePass, which: usize) {
        let s = self.scratch();
        let data = [&s.cells, &s.pair_start, &s.inc_fill][which];
        self.scan.record(pass, &self.scan_groups[which], data);
    }

    /// Records the grid, the binning and the pair counts: afterwards the pair starts hold the
    /// new list's length at [n] ([`ListBuilder::total`]).
    pub fn record_counts(&self, encoder: &mut wgpu::CommandEncoder, elements: usize) {
        let s = self.scratch();
        encoder.clear_buffer(&s.cells, 0, None);
        encoder.clear_buffer(&s.pair_start, 0, None);
        let n = elements as u64;
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, Pass::Bounds, n);
        self.dispatch(&mut pass, Pass::Grid, 1);
        self.dispatch(&mut pass, Pass::Bin, n);
        self.scan(&mut pass, 0);
        self.dispatch(&mut pass, Pass::Scatter, n);
        self.dispatch(&mut pass, Pass::CountPairs, n);
        self.scan(&mut pass, 1);
    }

    /// A scratch buffer of at least `2 n` words that is free until the next
    /// [`ListBuilder::record_counts`] (the cell counts, which it clears first), for the
    /// reorder's columns.
    pub fn column_scratch(&self) -> (&wgpu::Buffer, u64) {
        let cells = &self.scratch().cells;
        (cells, cells.size() / 4)
    }

    /// Where the new list's length lies: the pair starts' buffer, at this byte offset.
    pub fn total(&self, elements: usize) -> (&wgpu::Buffer, u64) {
        (&self.scratch().pair_start, 4 * elements as u64)
    }

    /// Records the new list's pairs and history into the fill buffers, from the old list.
    pub fn record_fill(&self, encoder: &mut wgpu::CommandEncoder, elements: usize) {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, Pass::FillPairs, elements as u64);
    }

    /// Records the incidence of the `contacts` pairs in the step's contact list.
    pub fn record_incidence(&self, encoder: &mut wgpu::CommandEncoder, elements: usize, contacts: usize) {
        encoder.clear_buffer(&self.scratch().inc_fill, 0, None);
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, Pass::CountIncidence, contacts as u64);
        self.scan(&mut pass, 2);
        self.dispatch(&mut pass, Pass::ScatterIncidence, contacts as u64);
        self.dispatch(&mut pass, Pass::SortIncidence, elements as u64);
    }
}

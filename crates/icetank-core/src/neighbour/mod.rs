//! Neighbour search: a sorted cell grid, a Verlet skin and the rebuild rule (SPEC §2, STYLE
//! "neighbour/"). O(N): particles are binned by counting sort and only the 27 surrounding
//! cells are searched.

use crate::bonds::{BondOutput, Bonds, Incidence};
use crate::math::{PairKey, Real, Vec3};
use crate::particles::{ParticleKind, Particles};
use serde::{Deserialize, Serialize};

/// Particles binned into cubic cells, cell index = x + nx (y + ny z).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct CellGrid {
    pub origin: Vec3,
    pub cell_size: Real,
    pub dims: [usize; 3],
    /// `cell_particles[cell_start[c]..cell_start[c+1]]` are the slots in cell c, ascending.
    pub cell_start: Vec<u32>,
    pub cell_particles: Vec<u32>,
}

/// Upper bound of cells per axis; a particle far outside is clamped into the border cells
/// (still correct, only slower) and the escape guard reports it.
const MAX_CELLS_PER_AXIS: usize = 4096;

impl CellGrid {
    pub fn build(positions: &[Vec3], cell_size: Real) -> Self {
        let mut lo = Vec3::splat(f64::INFINITY);
        let mut hi = Vec3::splat(f64::NEG_INFINITY);
        for p in positions {
            if p.is_finite() {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        if !lo.is_finite() {
            lo = Vec3::ZERO;
            hi = Vec3::ZERO;
        }
        let mut cell_size = cell_size;
        let mut dims;
        loop {
            let ext = (hi - lo) / cell_size;
            let axis = |e: f64| (e.min(MAX_CELLS_PER_AXIS as f64) as usize + 1).min(MAX_CELLS_PER_AXIS);
            dims = [axis(ext.x), axis(ext.y), axis(ext.z)];
            // Sparse or exploded states get coarser cells instead of a huge grid.
            if dims[0] * dims[1] * dims[2] <= 8 * positions.len() + 4096 {
                break;
            }
            cell_size *= 2.0;
        }
        let mut grid = CellGrid { origin: lo, cell_size, dims, cell_start: Vec::new(), cell_particles: Vec::new() };
        let n_cells = dims[0] * dims[1] * dims[2];
        let cells: Vec<u32> = positions.iter().map(|p| grid.cell_of(*p) as u32).collect();
        let mut start = vec![0u32; n_cells + 1];
        for &c in &cells {
            start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; positions.len()];
        for (i, &c) in cells.iter().enumerate() {
            members[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        grid.cell_start = start;
        grid.cell_particles = members;
        grid
    }

    #[inline]
    pub fn coords_of(&self, p: Vec3) -> [usize; 3] {
        let q = (p - self.origin) / self.cell_size;
        let c = |v: f64, n: usize| if v.is_finite() && v > 0.0 { (v as usize).min(n - 1) } else { 0 };
        [c(q.x, self.dims[0]), c(q.y, self.dims[1]), c(q.z, self.dims[2])]
    }

    /// Linear cell index, z fastest: the cells through the thickness of a sheet are neighbours
    /// in memory, so after a locality reorder an element's bonds to the layers above and below
    /// point a few slots away instead of a whole layer (N/layers) away.
    #[inline]
    pub fn cell_of(&self, p: Vec3) -> usize {
        let [x, y, z] = self.coords_of(p);
        z + self.dims[2] * (y + self.dims[1] * x)
    }

    #[inline]
    pub fn cell(&self, x: usize, y: usize, z: usize) -> &[u32] {
        let c = z + self.dims[2] * (y + self.dims[1] * x);
        &self.cell_particles[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
    }

    /// Calls `f(j)` for every particle in the cells overlapping the box [lo, hi].
    pub fn for_each_in_box(&self, lo: Vec3, hi: Vec3, mut f: impl FnMut(u32)) {
        if self.cell_particles.is_empty() {
            return;
        }
        let a = self.coords_of(lo);
        let b = self.coords_of(hi);
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    for &j in self.cell(x, y, z) {
                        f(j);
                    }
                }
            }
        }
    }

    /// Calls `f(j)` for every particle in the 27 cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, f: impl FnMut(u32)) {
        let h = Vec3::splat(self.cell_size);
        self.for_each_in_box(p - h, p + h, f);
    }
}

/// Every pair (i < j) with centre distance below `r_i + r_j + margin`, in a fixed order.
pub fn pairs_within(positions: &[Vec3], radii: &[Real], margin: Real) -> Vec<(u32, u32)> {
    let r_max = radii.iter().cloned().fold(0.0, f64::max);
    let grid = CellGrid::build(positions, 2.0 * r_max + margin);
    let mut out = Vec::new();
    for i in 0..positions.len() {
        grid.for_each_near(positions[i], |j| {
            let j = j as usize;
            if j > i {
                let reach = radii[i] + radii[j] + margin;
                if positions[i].distance_squared(positions[j]) < reach * reach {
                    out.push((i as u32, j as u32));
                }
            }
        });
    }
    out.sort_unstable();
    out
}

/// Unbonded sphere–sphere contact candidates with their tangential springs and the per-step
/// pair forces, plus the CSR gather structure.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ContactList {
    pub a: Vec<u32>,
    pub b: Vec<u32>,
    /// Stored tangential force on A, N.
    pub springs: Vec<Vec3>,
    /// Crushed depth δ_p of each pair, m (0 unless the ice crushes, physics.md "Crushing").
    pub crushed: Vec<Real>,
    pub outputs: Vec<BondOutput>,
    pub incidence: Incidence,
}

impl ContactList {
    pub fn len(&self) -> usize {
        self.a.len()
    }

    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }

    /// Adds a pair whose bond just broke, so contact takes over from the next step.
    pub fn push_broken_bond(&mut self, a: u32, b: u32) {
        self.a.push(a);
        self.b.push(b);
        self.springs.push(Vec3::ZERO);
        self.crushed.push(0.0);
        self.outputs.push(BondOutput::default());
    }

    pub fn rebuild_incidence(&mut self, n_particles: usize) {
        self.incidence = Incidence::build(n_particles, &self.a, &self.b);
    }
}

/// The Verlet list: rebuilt when any particle has moved more than half the skin since the last
/// build.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Neighbours {
    /// Extra search distance beyond touching, m.
    pub skin: Real,
    pub grid: CellGrid,
    pub contacts: ContactList,
    /// Positions at the last build.
    pub reference: Vec<Vec3>,
    pub builds: u64,
}

impl Neighbours {
    pub fn new(skin: Real) -> Self {
        Neighbours { skin, ..Default::default() }
    }

    /// Largest displacement since the last build, m.
    pub fn max_displacement(&self, positions: &[Vec3]) -> Real {
        if self.reference.len() != positions.len() {
            return f64::INFINITY;
        }
        crate::parallel::max_indexed(positions.len(), |i| positions[i].distance_squared(self.reference[i])).sqrt()
    }

    /// Rebuilds the grid and the contact list; tangential springs are carried over by the
    /// pair's stable labels, so contact history survives rebuilds and reordering.
    pub fn rebuild(&mut self, particles: &Particles, bonds: &Bonds, bond_incidence: &Incidence) {
        let n = particles.len();
        self.rebuild_grid(particles);

        // The list refers to the current slots (a reordering translates it first), so the
        // labels of its slots identify each pair across the rebuild.
        let labels = &particles.labels;
        let c = &self.contacts;
        // Springs are stored as the force on the pair's first element: keep whose it was.
        let mut history: Vec<(PairKey, u32, Vec3, Real)> = (0..c.len())
            .filter(|&k| c.springs[k] != Vec3::ZERO || c.crushed[k] != 0.0)
            .map(|k| {
                let la = labels[c.a[k] as usize];
                (PairKey::new(la, labels[c.b[k] as usize]), la, c.springs[k], c.crushed[k])
            })
            .collect();
        history.sort_unstable_by_key(|h| h.0);

        let grid = &self.grid;
        let skin = self.skin;
        let pos = &particles.positions;
        let radii = &particles.radii;
        let gone = |i: usize| particles.kinds[i] == ParticleKind::Crushed;
        let bonded = |i: usize, j: u32| {
            bond_incidence.of(i).iter().any(|&e| {
                let k = (e >> 1) as usize;
                let other = if e & 1 == 0 { bonds.b[k] } else { bonds.a[k] };
                other == j && bonds.intact[k]
            })
        };
        // Pairs of each chunk of particles, found in parallel and joined in chunk order.
        const CHUNK: usize = 512;
        let find = |chunk: usize| -> Vec<(u32, u32)> {
            let mut out = Vec::new();
            for i in (chunk * CHUNK..((chunk + 1) * CHUNK).min(n)).filter(|&i| !gone(i)) {
                let first = out.len();
                grid.for_each_near(pos[i], |j| {
                    if j as usize > i && !gone(j as usize) {
                        let reach = radii[i] + radii[j as usize] + skin;
                        if pos[i].distance_squared(pos[j as usize]) < reach * reach && !bonded(i, j) {
                            out.push((i as u32, j));
                        }
                    }
                });
                out[first..].sort_unstable();
            }
            out
        };
        let chunks = n.div_ceil(CHUNK);
        #[cfg(feature = "parallel")]
        let found: Vec<Vec<(u32, u32)>> = {
            use rayon::prelude::*;
            (0..chunks).into_par_iter().map(find).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let found: Vec<Vec<(u32, u32)>> = (0..chunks).map(find).collect();

        let total: usize = found.iter().map(Vec::len).sum();
        let c = &mut self.contacts;
        c.a.clear();
        c.b.clear();
        c.springs.clear();
        c.crushed.clear();
        c.a.reserve(total);
        c.b.reserve(total);
        c.springs.reserve(total);
        c.crushed.reserve(total);
        for &(i, j) in found.iter().flatten() {
            c.a.push(i);
            c.b.push(j);
            let key = PairKey::new(labels[i as usize], labels[j as usize]);
            let (spring, crushed) = match history.binary_search_by_key(&key, |h| h.0) {
                Ok(at) if history[at].1 == labels[i as usize] => (history[at].2, history[at].3),
                Ok(at) => (-history[at].2, history[at].3),
                Err(_) => (Vec3::ZERO, 0.0),
            };
            c.springs.push(spring);
            c.crushed.push(crushed);
        }
        c.outputs.clear();
        c.outputs.resize(total, BondOutput::default());
        c.rebuild_incidence(n);
        self.reference.clone_from(&particles.positions);
        self.builds += 1;
    }

    /// The grid of a rebuild, over the current positions, with cells of 2 r_max + skin.
    pub fn rebuild_grid(&mut self, particles: &Particles) {
        let r_max = particles.radii.iter().cloned().fold(0.0, f64::max);
        self.grid = CellGrid::build(&particles.positions, 2.0 * r_max + self.skin);
    }

    /// Translates the list to a new particle order (`new_slot[old]`) before a rebuild.
    pub fn remap(&mut self, new_slot: &[u32]) {
        for k in 0..self.contacts.len() {
            self.contacts.a[k] = new_slot[self.contacts.a[k] as usize];
            self.contacts.b[k] = new_slot[self.contacts.b[k] as usize];
        }
        self.reference.clear();
    }
}

/// Order of slots sorted by grid cell (ties by slot): the locality reordering.
pub fn cell_order(grid: &CellGrid, positions: &[Vec3]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    order.sort_by_key(|&i| (grid.cell_of(positions[i as usize]), i));
    order
}

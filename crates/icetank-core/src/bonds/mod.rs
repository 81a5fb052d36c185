//! Parallel bonds (Potyondy & Cundall 2004; SPEC §2.4, paper eqs. 1–3): store, update, failure.

mod lanes;
pub mod pass;

use crate::math::{Real, Vec3, project_keep_length};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Micro parameters of the bond model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondParameters {
    /// Element modulus E_p, Pa: k̄_n = E_p / d₀.
    pub modulus: Real,
    /// Poisson ratio ν: k̄_s = k̄_n / (2(1+ν)).
    pub poisson: Real,
    /// Tensile strength σ_b^n, Pa.
    pub normal_strength: Real,
    /// Cohesion of the shear strength σ_b^s, Pa.
    pub shear_strength: Real,
    /// Mohr–Coulomb friction μ_b: τ^s = σ_b^s + μ_b·max(0, σ_c).
    pub friction: Real,
    /// Bond disk radius multiplier λ̄: R̄ = λ̄ min(R_A, R_B).
    pub radius_multiplier: Real,
    /// Damping ratio ζ_b of every bond spring (0 = none).
    pub damping_ratio: Real,
}

impl BondParameters {
    /// Normal stiffness of a bond of rest length d₀ between spheres of radii ra, rb, N/m.
    pub fn normal_stiffness(&self, ra: Real, rb: Real, rest_length: Real) -> Real {
        let rbar = self.radius_multiplier * ra.min(rb);
        self.modulus / rest_length * PI * rbar * rbar
    }
}

/// Why a bond failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BreakMode {
    Tensile,
    Shear,
    /// The mean compressive stress −F_n/A passed the ice's crushing strength, or one of the
    /// two elements was crushed away at a structure or another element.
    Crushing,
}

impl BreakMode {
    pub fn as_str(self) -> &'static str {
        match self {
            BreakMode::Tensile => "tensile",
            BreakMode::Shear => "shear",
            BreakMode::Crushing => "crushing",
        }
    }
}

/// A bond failure, logged at the step it happens.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondBreak {
    /// Simulated time, s.
    pub time: Real,
    /// Stable labels of the two elements.
    pub labels: (u32, u32),
    /// Bond centre, m.
    pub position: Vec3,
    pub mode: BreakMode,
    /// σ_max and τ_max at failure, Pa.
    pub normal_stress: Real,
    pub shear_stress: Real,
}

/// Mutable state of one intact bond: the incremental springs (the normal force is total:
/// it follows from the positions). Whether the bond holds is kept beside it in
/// [`Bonds::intact`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondState {
    /// Shear force on element A, N.
    pub shear_force: Vec3,
    /// Bending moment on element A, N·m.
    pub bend_moment: Vec3,
    /// Twisting moment on A about the bond axis (A → B), N·m.
    pub twist_moment: Real,
}

/// What a bond applies this step: the force and moment on A (B gets −F and −M + d × F).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondOutput {
    pub force_on_a: Vec3,
    pub torque_on_a: Vec3,
}

/// Inputs of one bond update.
#[derive(Clone, Copy, Debug)]
pub struct BondInput {
    pub pa: Vec3,
    pub pb: Vec3,
    pub va: Vec3,
    pub vb: Vec3,
    pub wa: Vec3,
    pub wb: Vec3,
    pub ra: Real,
    pub rb: Real,
    /// Effective mass and moment of inertia of the pair, for damping.
    pub mass: Real,
    pub inertia: Real,
    pub rest_length: Real,
    pub dt: Real,
    /// Crushing strength σ_cr of the ice, Pa: the bond fails when −F_n/A exceeds it
    /// (infinite: never in compression).
    pub crushing_strength: Real,
}

/// Result of one bond update.
#[derive(Clone, Copy, Debug)]
pub struct BondUpdate {
    pub state: BondState,
    pub output: BondOutput,
    /// Some when the bond failed this step, with σ_max and τ_max.
    pub failure: Option<(BreakMode, Real, Real)>,
    pub centre: Vec3,
    /// Energy the bond's dashpots took out over this step, J.
    pub damped: Real,
    /// At failure: the elastic energy the bond held less what the contact that replaces it
    /// holds at once (½ k_n δ² when the pair is pressed together), J. The energy of fracture.
    pub released: Real,
}

/// The parts of the bond law that depend on the material only, computed once per pass: the
/// bond update then needs 6 divisions and 7 square roots instead of 14 and 9 (its arithmetic
/// is most of the step, docs/performance.md).
#[derive(Clone, Copy, Debug)]
pub struct BondLaw {
    p: BondParameters,
    /// k_s / k_n = 1 / (2 (1 + ν)).
    shear_over_normal: Real,
    /// √(k_s / k_n) and √(k_s J / (k_n I)) = √(1 / (1 + ν)): the dashpots' ratios.
    shear_ratio: Real,
    twist_ratio: Real,
}

impl BondLaw {
    pub fn new(p: &BondParameters) -> Self {
        let shear_over_normal = 0.5 / (1.0 + p.poisson);
        BondLaw {
            p: *p,
            shear_over_normal,
            shear_ratio: shear_over_normal.sqrt(),
            twist_ratio: (1.0 / (1.0 + p.poisson)).sqrt(),
        }
    }

    /// Updates one intact bond (SPEC §2.4): total normal force, incremental shear, twist and
    /// bending rotated into the current frame, damping, stresses of paper eq. 1, failure.
    #[inline]
    pub fn update(&self, s: BondState, b: BondInput) -> BondUpdate {
        let p = &self.p;
        let d = b.pb - b.pa;
        let dist = d.length();
        let n = d * (1.0 / dist);
        let rbar = p.radius_multiplier * b.ra.min(b.rb);
        let r2 = rbar * rbar;
        let area = PI * r2;
        let inertia = 0.25 * PI * r2 * r2;
        let polar = 2.0 * inertia;
        // σ = F_n/A + |M_b| r̄/I and τ = |F_s|/A + |M_t| r̄/J, with J = 2I.
        let per_area = 1.0 / area;
        let bend_factor = rbar / inertia;
        let kn = p.modulus / b.rest_length;
        let ks = kn * self.shear_over_normal;
        let centre = b.pa + n * (b.ra + 0.5 * (dist - b.ra - b.rb));
        let vrel = (b.vb + b.wb.cross(centre - b.pb)) - (b.va + b.wa.cross(centre - b.pa));
        let vn = vrel.dot(n);
        let vs = vrel - n * vn;
        let wrel = b.wb - b.wa;
        let wt = wrel.dot(n);
        let wbend = wrel - n * wt;

        let normal_force = kn * area * (dist - b.rest_length);
        let shear_force = project_keep_length(s.shear_force, n) + vs * (ks * area * b.dt);
        let twist_moment = s.twist_moment + ks * polar * wt * b.dt;
        let bend_moment = project_keep_length(s.bend_moment, n) + wbend * (kn * inertia * b.dt);

        let sigma = normal_force * per_area + bend_moment.length() * bend_factor;
        let tau = shear_force.length() * per_area + twist_moment.abs() * (0.5 * bend_factor);
        let compression = (-normal_force * per_area).max(0.0);
        let tau_strength = p.shear_strength + p.friction * compression;
        let tensile = sigma > p.normal_strength;
        let sheared = tau > tau_strength;
        let crushed = compression > b.crushing_strength;
        if tensile || sheared || crushed {
            let mode = if crushed {
                BreakMode::Crushing
            } else if tensile && (!sheared || sigma / p.normal_strength >= tau / tau_strength) {
                BreakMode::Tensile
            } else {
                BreakMode::Shear
            };
            let held = 0.5 * normal_force * normal_force / (kn * area)
                + 0.5 * shear_force.length_squared() / (ks * area)
                + 0.5 * twist_moment * twist_moment / (ks * polar)
                + 0.5 * bend_moment.length_squared() / (kn * inertia);
            let pressed = (b.ra + b.rb - dist).max(0.0);
            let contact = 0.5 * crate::contact::sphere_sphere_stiffness(p.modulus, b.ra, b.rb) * pressed * pressed;
            return BondUpdate {
                state: s,
                output: BondOutput::default(),
                failure: Some((mode, sigma, tau)),
                centre,
                damped: 0.0,
                released: held - contact,
            };
        }

        // Dashpots c = 2ζ√(m k) for each spring; k_s/k_n = 1/(2(1+ν)) and k_s J/(k_n I) =
        // 1/(1+ν) share one square root per kind.
        let (mut damp_n, mut damp_s, mut damp_t, mut damp_b) = (0.0, Vec3::ZERO, 0.0, Vec3::ZERO);
        let mut damped = 0.0;
        if p.damping_ratio > 0.0 {
            let z2 = 2.0 * p.damping_ratio;
            let cn = z2 * (b.mass * kn * area).sqrt();
            let cb = z2 * (b.inertia * kn * inertia).sqrt();
            damp_n = cn * vn;
            damp_s = vs * (cn * self.shear_ratio);
            damp_t = cb * self.twist_ratio * wt;
            damp_b = wbend * cb;
            // Each dashpot resists its own relative rate: c v² ≥ 0.
            damped = (damp_n * vn + damp_s.dot(vs) + damp_t * wt + damp_b.dot(wbend)) * b.dt;
        }

        let shear_total = shear_force + damp_s;
        let force_on_a = n * (normal_force + damp_n) + shear_total;
        let torque_on_a = (centre - b.pa).cross(shear_total) + n * (twist_moment + damp_t) + bend_moment + damp_b;
        BondUpdate {
            state: BondState { shear_force, bend_moment, twist_moment },
            output: BondOutput { force_on_a, torque_on_a },
            failure: None,
            centre,
            damped,
            released: 0.0,
        }
    }
}

/// Elastic energy stored in an intact bond of current length `length`, J (for conservation
/// checks).
pub fn bond_energy(p: &BondParameters, s: &BondState, ra: Real, rb: Real, rest_length: Real, length: Real) -> Real {
    let rbar = p.radius_multiplier * ra.min(rb);
    let area = PI * rbar * rbar;
    let inertia = 0.25 * PI * rbar.powi(4);
    let polar = 2.0 * inertia;
    let kn = p.modulus / rest_length;
    let ks = kn / (2.0 * (1.0 + p.poisson));
    let normal_force = kn * area * (length - rest_length);
    0.5 * normal_force * normal_force / (kn * area)
        + 0.5 * s.shear_force.length_squared() / (ks * area)
        + 0.5 * s.twist_moment * s.twist_moment / (ks * polar)
        + 0.5 * s.bend_moment.length_squared() / (kn * inertia)
}

/// The springs of eight consecutive bonds, component by component: lane l is bond
/// `8 · block + l`. The vectorised bond pass loads and stores each component of a block as one
/// register; unused lanes of the last block stay zero. Aligned as an f64 only: a Vec of
/// 64-byte-aligned blocks grows by copying (the allocator cannot extend it in place), and that
/// copy raised the peak memory of building 50,220 elements by 300 B per element.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct StateBlock {
    /// x, y, z of the shear force on A, N.
    pub shear_force: [[Real; 8]; 3],
    /// x, y, z of the bending moment on A, N·m.
    pub bend_moment: [[Real; 8]; 3],
    /// Twisting moment on A about the bond axis, N·m.
    pub twist_moment: [Real; 8],
}

impl StateBlock {
    #[inline(always)]
    pub fn get(&self, l: usize) -> BondState {
        let v = |c: &[[Real; 8]; 3]| Vec3::new(c[0][l], c[1][l], c[2][l]);
        BondState {
            shear_force: v(&self.shear_force),
            bend_moment: v(&self.bend_moment),
            twist_moment: self.twist_moment[l],
        }
    }

    #[inline(always)]
    pub fn set(&mut self, l: usize, s: BondState) {
        for (c, x) in s.shear_force.to_array().into_iter().enumerate() {
            self.shear_force[c][l] = x;
        }
        for (c, x) in s.bend_moment.to_array().into_iter().enumerate() {
            self.bend_moment[c][l] = x;
        }
        self.twist_moment[l] = s.twist_moment;
    }
}

/// Every bond's [`BondState`], in [`StateBlock`]s of eight.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondStates {
    blocks: Vec<StateBlock>,
    len: usize,
}

impl BondStates {
    /// Bonds per block.
    pub const BLOCK: usize = 8;

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub fn get(&self, k: usize) -> BondState {
        assert!(k < self.len, "bond {k} of {}", self.len);
        self.blocks[k / Self::BLOCK].get(k % Self::BLOCK)
    }

    #[inline]
    pub fn set(&mut self, k: usize, s: BondState) {
        assert!(k < self.len, "bond {k} of {}", self.len);
        self.blocks[k / Self::BLOCK].set(k % Self::BLOCK, s);
    }

    pub fn push(&mut self, s: BondState) {
        if self.len.is_multiple_of(Self::BLOCK) {
            self.blocks.push(StateBlock::default());
        }
        self.len += 1;
        self.set(self.len - 1, s);
    }

    pub fn iter(&self) -> impl Iterator<Item = BondState> + '_ {
        (0..self.len).map(|k| self.get(k))
    }

    /// The blocks, for the bond pass: bond k is lane k % 8 of block k / 8.
    pub fn blocks_mut(&mut self) -> &mut [StateBlock] {
        &mut self.blocks
    }

    pub fn swap(&mut self, a: usize, b: usize) {
        let (x, y) = (self.get(a), self.get(b));
        self.set(a, y);
        self.set(b, x);
    }
}

/// The bond network: topology (element slots, rest lengths) and per-bond state.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Bonds {
    pub a: Vec<u32>,
    pub b: Vec<u32>,
    pub rest_lengths: Vec<Real>,
    pub states: BondStates,
    /// False once the bond has failed (bonds are flagged, never deleted).
    pub intact: Vec<bool>,
    pub outputs: Vec<BondOutput>,
    /// Bonds still intact.
    pub intact_count: usize,
}

impl Bonds {
    pub fn len(&self) -> usize {
        self.a.len()
    }

    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }

    pub fn push(&mut self, a: u32, b: u32, rest_length: Real) {
        self.a.push(a);
        self.b.push(b);
        self.rest_lengths.push(rest_length);
        self.states.push(BondState::default());
        self.intact.push(true);
        self.outputs.push(BondOutput::default());
        self.intact_count += 1;
    }

    /// Follows a particle permutation (`new_slot[old]`) and re-sorts bonds by their first
    /// element for locality. Returns the bond order applied (new bond k = old bond order[k]).
    pub fn remap(&mut self, new_slot: &[u32]) -> Vec<u32> {
        for k in 0..self.len() {
            let (x, y) = (new_slot[self.a[k] as usize], new_slot[self.b[k] as usize]);
            self.a[k] = x.min(y);
            self.b[k] = x.max(y);
        }
        let mut order: Vec<u32> = (0..self.len() as u32).collect();
        order.sort_by_key(|&k| (self.a[k as usize], self.b[k as usize]));
        let order = crate::parallel::Permutation::new(order);
        order.apply(&mut self.a);
        order.apply(&mut self.b);
        order.apply(&mut self.rest_lengths);
        order.apply(&mut self.intact);
        order.apply(&mut self.outputs);
        order.apply_by_swaps(|x, y| self.states.swap(x, y));
        order.into_order()
    }

    /// Intact bonds per particle slot.
    pub fn intact_per_particle(&self, n_particles: usize) -> Vec<u8> {
        let mut count = vec![0u8; n_particles];
        for k in 0..self.len() {
            if self.intact[k] {
                count[self.a[k] as usize] += 1;
                count[self.b[k] as usize] += 1;
            }
        }
        count
    }
}

/// Per-particle incidence lists in CSR form: `entries[start[i]..start[i+1]]` hold
/// `index << 1 | side` (side 0: the particle is A, 1: it is B). The one gather structure for
/// bonds and contacts: each particle sums its own entries in a fixed order.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Incidence {
    pub start: Vec<u32>,
    pub entries: Vec<u32>,
}

impl Incidence {
    pub fn build(n_particles: usize, a: &[u32], b: &[u32]) -> Self {
        let mut start = vec![0u32; n_particles + 1];
        for k in 0..a.len() {
            start[a[k] as usize + 1] += 1;
            start[b[k] as usize + 1] += 1;
        }
        for i in 0..n_particles {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut entries = vec![0u32; start[n_particles] as usize];
        for k in 0..a.len() {
            let ia = a[k] as usize;
            entries[fill[ia] as usize] = (k as u32) << 1;
            fill[ia] += 1;
            let ib = b[k] as usize;
            entries[fill[ib] as usize] = ((k as u32) << 1) | 1;
            fill[ib] += 1;
        }
        Incidence { start, entries }
    }

    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.entries[self.start[i] as usize..self.start[i + 1] as usize]
    }
}

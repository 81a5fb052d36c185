//! Virtual material tests (SPEC §5): they map the micro parameters (E_p, σ_b) to what an ice
//! engineer measures (σ_f, σ_c, E), at the production resolution.
//!
//! - In air, loaded by slow rigid tools: three-point bending and uniaxial compression.
//! - In the tank, as a basin measures its ice (docs/calibration.md): the in-situ cantilever
//!   beam cut in the floating sheet and broken at its tip in about a second, and the
//!   plate-deflection test of the intact floating sheet (E and l_c from Hertz's solution).
//!
//! Each test runs its steps on the [`Stepper`] it is given: the CPU's ([`CpuStepper`]) or a
//! GPU's, one stepper for all the tests of a calibration.
//!
//! [`CpuStepper`]: crate::stepper::CpuStepper

use crate::bonds::BondParameters;
use crate::lattice::{add_bonded_sites, hcp_block, thickness_of};
use crate::math::{Real, Vec3};
use crate::stepper::{Stepper, StepperError, edit_world};
use crate::structures::{Motion, Structure, shapes};
use crate::{ContactMaterial, World, WorldParameters};
use serde::{Deserialize, Serialize};

/// Specimen resolution and loading of a virtual test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Specimen {
    pub radius: Real,
    pub layers: u32,
    /// Beam span over thickness (three-point bending).
    pub span_ratio: Real,
    /// Beam and prism width over thickness.
    pub width_ratio: Real,
    /// Tool speed, m/s.
    pub speed: Real,
    /// Element density, kg/m³.
    pub density: Real,
    /// In-situ cantilever: beam length over thickness (the load acts at this distance from the
    /// root).
    pub cantilever_ratio: Real,
    /// In-situ cantilever: the tool moves at the speed that would bring an elastic beam of the
    /// element modulus to the bond strength at the root in this time, s (the basin's "breaks in
    /// about a second").
    pub loading_time: Real,
    /// Water density of the in-situ tests, kg/m³.
    pub water_density: Real,
    /// Which test gives σ_f (and, with a modulus target, which gives E).
    pub method: Method,
}

/// How the calibration measures the flexural strength and the modulus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// In-situ cantilever (loaded down) for σ_f, plate deflection for E: the basin's tests.
    Cantilever,
    /// Three-point bending in air for σ_f and E.
    ThreePoint,
}

impl Method {
    /// The virtual test that measures σ_f.
    pub fn flexural_test(self) -> &'static str {
        match self {
            Method::Cantilever => "in-situ cantilever",
            Method::ThreePoint => "three-point bending",
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Method::Cantilever => "cantilever",
            Method::ThreePoint => "three-point",
        }
    }
}

impl Specimen {
    pub fn new(radius: Real, layers: u32) -> Self {
        Specimen {
            radius,
            layers,
            span_ratio: 8.0,
            width_ratio: 2.0,
            speed: 0.005,
            density: 900.0,
            cantilever_ratio: 6.0,
            loading_time: 1.0,
            water_density: 1035.0,
            method: Method::Cantilever,
        }
    }

    pub fn thickness(&self) -> Real {
        thickness_of(self.radius, self.layers)
    }
}

/// Result of one virtual test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestResult {
    /// Flexural (σ_f = 3 F S / (2 b h²)) or compressive (F / A) strength, Pa.
    pub strength: Real,
    /// Effective modulus from the elastic slope, Pa.
    pub modulus: Real,
    /// Peak tool force, N.
    pub peak_force: Real,
    /// Width of sheet the specimen stands for ([`effective_width`]), m: the beam and prism
    /// formulas use it.
    pub width: Real,
    pub elements: usize,
    pub steps: u64,
    /// The tool's speed, m/s: the specimen's `speed` in three-point bending and compression,
    /// the speed that broke the in-situ cantilever in about its `loading_time`. (0 in a
    /// result stored before it was recorded.)
    #[serde(default)]
    pub tool_speed: Real,
    /// The tool's travel when the specimen came apart (the cantilever's tip from its root
    /// sheet, the beam's ends from each other), m; 0 where it did not (compression) or in a
    /// result stored before it was recorded.
    #[serde(default)]
    pub failure_travel: Real,
}

fn world_for(bonds: BondParameters) -> World {
    let material = ContactMaterial {
        modulus: bonds.modulus,
        poisson: bonds.poisson,
        friction: 0.2,
        restitution: 0.3,
        crushing_strength: None,
    };
    let params = WorldParameters { gravity: Vec3::ZERO, reorder_every: 0, ..Default::default() };
    World::new(params, bonds, material)
}

/// Hands a test's newly built world to `stepper`, which may have run another test's world
/// before (at the same step count: a stepper that keeps the state on a device takes this one up
/// at its first step), and lets it keep on its device what the test reads only at its samples
/// ([`Stepper::set_lazy`]: the tool's load and travel and the bond failures come back at every
/// `advance`, the elements where a test syncs).
fn start_test(stepper: &mut dyn Stepper) {
    stepper.reload();
    stepper.set_lazy(true);
}

/// A test's history: (tool travel, m; force on the tool along the loading direction, N).
pub type Curve = Vec<(Real, Real)>;

/// What [`load_until_failure`] saw.
#[derive(Clone, Debug, PartialEq)]
pub struct Loaded {
    /// (tool travel, m; force on the tool along the loading direction, N), a sample every
    /// [`SAMPLE_STEPS`] steps.
    pub curve: Curve,
    /// The travel at which the specimen came apart, m, where it did: its pieces no longer
    /// joined, or joined through one layer of the sheet alone ([`severed`]).
    pub parted: Option<Real>,
    /// The travel at the first sample that found a bond broken, m: the end of the elastic
    /// loading.
    pub first_break: Option<Real>,
}

/// Runs the loading until the specimen has failed; returns its history ([`Loaded`]). Failed:
/// the specimen has come apart between the two groups of elements `pieces` names (slots: a
/// beam's tip and its clamped root, its ends over the two supports), the history ending with
/// the sample that found it so ([`severed`]: joined through one layer of the sheet at most);
/// or bonds have broken and the force has stayed below 40 % of its peak while the tool moved a
/// further quarter of its travel at the peak. (A momentary dip — a bond breaking under the
/// tool, ringing — is not a failure: the loading to the peak lasts many periods of the
/// specimen, so a quarter of it outlasts them.) What the tool feels after the pieces part is no
/// longer the specimen's strength: a broken beam pressed on levers its broken face against the
/// sheet it came from and jams there, for forces up to twice its failure load (the in-situ
/// cantilever at 2 layers) and four times (at 4 layers, hanging from its bottom layer), which a
/// basin's test does not count either.
pub fn load_until_failure(
    w: &mut World,
    stepper: &mut dyn Stepper,
    axis: Vec3,
    max_travel: Real,
    pieces: Option<(&[usize], &[usize])>,
) -> Result<Loaded, StepperError> {
    let mut history = Vec::new();
    let mut first_break = None;
    let mut peak: (Real, Real) = (0.0, 0.0);
    let mut low_since: Option<Real> = None;
    let start = w.structures[0].position;
    // Failures count from the start of the loading (a floating specimen may crack settling).
    let broken_before = w.broken;
    let mut broken_checked = w.broken;
    let layers = layers_of(w);
    loop {
        stepper.advance(w, SAMPLE_STEPS, &mut [])?;
        let travel = (w.structures[0].position - start).dot(axis);
        let f = -w.structures[0].load.force.dot(axis);
        history.push((travel, f));
        if w.broken > broken_before && first_break.is_none() {
            first_break = Some(travel);
        }
        if let Some((a, b)) = pieces.filter(|_| w.broken > broken_checked) {
            broken_checked = w.broken;
            if severed(w, &layers, a, b) {
                return Ok(Loaded { curve: history, parted: Some(travel), first_break });
            }
        }
        if f > peak.1 {
            peak = (travel, f);
        }
        if w.broken > broken_before && f < 0.4 * peak.1 {
            let since = *low_since.get_or_insert(travel);
            if travel - since >= 0.25 * peak.0 {
                return Ok(Loaded { curve: history, parted: None, first_break });
            }
        } else {
            low_since = None;
        }
        if travel > max_travel {
            return Ok(Loaded { curve: history, parted: None, first_break });
        }
    }
}

/// The layer of the sheet each element lies in (0 at the bottom), from its height now: a
/// specimen's layers lie 2√(2/3) R apart ([`crate::lattice::LAYER_RATIO`]).
fn layers_of(w: &World) -> Vec<u32> {
    let p = &w.particles;
    let bottom = p.positions.iter().map(|x| x.z).fold(Real::INFINITY, Real::min);
    let spacing = 2.0 * p.radii.iter().copied().fold(0.0, Real::max) * crate::lattice::LAYER_RATIO;
    p.positions.iter().map(|x| ((x.z - bottom) / spacing).round().max(0.0) as u32).collect()
}

/// Whether the pieces `a` and `b` (slots) of a specimen whose elements lie in `layers`
/// ([`layers_of`]) have come apart: no intact bonds join them, or, in a sheet of more than one
/// layer, they are joined through one layer alone. One layer of bonds is a hinge: it holds the
/// broken piece as a tie but carries none of the section's bending moment, and the load the
/// tool feels from then on is the broken piece jamming on the face it broke from. At 4 layers
/// the in-situ cantilever loaded down hangs from its bottom layer at the peak of its load; the
/// force then falls to about 40 % of it within 0.04 mm of travel and climbs to four times it, the
/// broken beam levered against the root sheet, before the bottom layer tears.
fn severed(w: &World, layers: &[u32], a: &[usize], b: &[usize]) -> bool {
    // Pieces with no bond between them are unjoined without any layer as well.
    match layers.iter().copied().max().unwrap_or(0) {
        0 => !joined(w, a, b, |_| true),
        deepest => (0..=deepest).any(|l| !joined(w, a, b, |i| layers[i] != l)),
    }
}

/// Whether intact bonds between the elements that `keep` keeps join some element of `a` to
/// some element of `b` (slots). A union–find over the bonds, written here: the specimens hold
/// at most a few thousand elements, and it runs only at a sample after a bond broke.
fn joined(w: &World, a: &[usize], b: &[usize], keep: impl Fn(usize) -> bool) -> bool {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..w.particles.len()).collect();
    let bonds = &w.bonds;
    for k in (0..bonds.len()).filter(|&k| bonds.intact[k]) {
        let (i, j) = (bonds.a[k] as usize, bonds.b[k] as usize);
        if keep(i) && keep(j) {
            let (x, y) = (root(&mut parent, i), root(&mut parent, j));
            parent[x] = y;
        }
    }
    let roots: std::collections::BTreeSet<usize> =
        a.iter().filter(|&&i| keep(i)).map(|&i| root(&mut parent, i)).collect();
    b.iter().filter(|&&j| keep(j)).any(|&j| roots.contains(&root(&mut parent, j)))
}

/// Steps between the samples of a test's history ([`load_until_failure`]).
const SAMPLE_STEPS: u64 = 10;

/// A load cell's response time as a fraction of the test's time to failure.
const LOAD_CELL_RESPONSE: Real = 0.02;

/// What a load cell reads of a test's force history (sampled every [`SAMPLE_STEPS`] steps of
/// `dt`): the force averaged over its response time, [`LOAD_CELL_RESPONSE`] of the time the
/// test took to fail, s. Each bond that breaks sets the specimen ringing (and the tool
/// rattles on it), and single samples of the contact force then peak far above the load the
/// specimen carries: 3.44 N against a 2.6 N envelope in three-point bending at 2 layers,
/// 2.69 N read through this cell (2.77 N through half of it, 2.67 N through 2.5 times it).
/// A test's strength is the peak of what the cell reads, as a basin's load cell would give.
fn load_cell(history: &[(Real, Real)], time_to_failure: Real, dt: Real) -> Curve {
    let window = ((LOAD_CELL_RESPONSE * time_to_failure / (SAMPLE_STEPS as Real * dt)).round() as usize).max(1);
    moving_average(history, window)
}

/// The force of a (travel, force) history averaged over `window` samples centred on each
/// sample (fewer at the ends).
fn moving_average(h: &[(Real, Real)], window: usize) -> Vec<(Real, Real)> {
    let half = window / 2;
    (0..h.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(h.len()));
            (h[i].0, h[a..b].iter().map(|p| p.1).sum::<Real>() / (b - a) as Real)
        })
        .collect()
}

/// The travel at the history's largest force, m.
fn peak_travel(h: &[(Real, Real)]) -> Real {
    h.iter().fold((0.0, Real::NEG_INFINITY), |best, p| if p.1 > best.1 { *p } else { best }).0
}

/// Slope of force against displacement between 20 % and 60 % of the peak, N/m, over the
/// elastic loading: the samples before the first bond broke (`elastic_end`, the travel there),
/// or where fewer than two of those lie in that band, all before the peak. After the first
/// break the force dips and rings (and, read through the load cell, bends): the band of a
/// beam that first breaks at half its peak would take in the ringing and the softened beam.
/// Three-point bending at 4 layers gave E = 5.26 MPa so, 7.5 MPa without them (E_p = 7.5 MPa).
fn elastic_slope(h: &[(Real, Real)], peak: Real, elastic_end: Option<Real>) -> Real {
    let band = |end: Real| -> Vec<&(Real, Real)> {
        h.iter()
            .take_while(|p| p.1 < 0.999 * peak && p.0 < end)
            .filter(|p| p.1 >= 0.2 * peak && p.1 <= 0.6 * peak)
            .collect()
    };
    let mut pts = band(elastic_end.unwrap_or(Real::INFINITY));
    if pts.len() < 2 {
        pts = band(Real::INFINITY);
    }
    if pts.len() < 2 {
        return 0.0;
    }
    let n = pts.len() as Real;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<Real>() / n, pts.iter().map(|p| p.1).sum::<Real>() / n);
    let sxy: Real = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: Real = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// The width of sheet that a lattice strip along x stands for, m: its elements per unit
/// length, each standing for the in-plane cell area 2√3 R² of one layer ([`element_volume`]),
/// over the layers. A strip cut b wide holds only the rows that fit in it (three rows of √3 R
/// at 2 layers and b = 2h: 43 mm of a nominal 60 mm), and its mass, stiffness and strength are
/// those of that width. Counted in the half-open window [x0, x0 + 2R m), m = ⌊(x1 − x0)/2R⌋,
/// where each full row has exactly m sites; the window must lie where every row is full.
///
/// [`element_volume`]: crate::lattice::element_volume
pub fn effective_width(positions: &[Vec3], radius: Real, layers: u32, x0: Real, x1: Real) -> Real {
    let m = ((x1 - x0) / (2.0 * radius)).floor().max(1.0);
    let end = x0 + 2.0 * radius * m;
    let count = positions.iter().filter(|p| p.x >= x0 && p.x < end).count() as Real;
    count * 3f64.sqrt() * radius / (layers as Real * m)
}

/// Three-point bending of a beam (span S = span_ratio·h, width b = width_ratio·h) on two
/// fixed rigid cylinders, loaded at mid-span by a rigid cylinder moving down at `speed`.
/// σ_f = 3 F_max S / (2 b h²) from the peak the load cell reads; E from the slope k of the
/// loading before the first bond breaks, E = k S³ / (4 b h³) (the tool's travel includes the
/// rollers' contact compliance, yet at 2 and 3 layers this E is above the plate test's, not
/// examined: docs/calibration.md); b is the beam's [`effective_width`].
pub fn three_point_bending(
    bonds: BondParameters,
    s: &Specimen,
    stepper: &mut dyn Stepper,
) -> Result<TestResult, StepperError> {
    Ok(three_point_bending_curve(bonds, s, stepper)?.0)
}

/// [`three_point_bending`] with its curve (tool travel, m; force, N).
pub fn three_point_bending_curve(
    bonds: BondParameters,
    s: &Specimen,
    stepper: &mut dyn Stepper,
) -> Result<(TestResult, Vec<(Real, Real)>), StepperError> {
    let h = s.thickness();
    let span = s.span_ratio * h;
    let b = s.width_ratio * h;
    let length = span + 4.0 * s.radius + 0.5 * h;
    let mut w = world_for(bonds);
    let sites = hcp_block(length, b, s.radius, s.layers);
    add_bonded_sites(
        &mut w.particles,
        &mut w.bonds,
        &sites,
        s.radius,
        s.layers,
        s.density,
        0.0,
        Vec3::new(-0.5 * length, -0.5 * b, 0.0),
        0,
    );
    let tool_r = 0.25 * h;
    let roller = |x: Real, z: Real| {
        // A cylinder along y: build along z and turn the vertices.
        let mut m = shapes::cylinder(2.0 * tool_r, -0.6 * b - s.radius, 0.6 * b + s.radius, 48);
        for v in m.vertices.iter_mut() {
            *v = Vec3::new(v.x, v.z, v.y);
        }
        let (m, _) = crate::structures::mesh::TriMesh::from_indexed(m.vertices, m.triangles);
        (m, Vec3::new(x, 0.0, z))
    };
    let (mesh, at) = roller(0.0, h + tool_r + 0.1 * s.radius);
    let down = Motion::Tow { velocity: Vec3::new(0.0, 0.0, -s.speed), start: 0.0, ramp: 0.002 };
    w.structures.push(Structure::new("indenter", mesh, at, down, 0.0));
    for x in [-0.5 * span, 0.5 * span] {
        let (mesh, at) = roller(x, -tool_r);
        w.structures.push(Structure::new("support", mesh, at, Motion::Fixed, 0.0));
    }
    w.params.dt = 0.2 * w.critical_time_step();
    w.params.background_damping = quasi_static_damping(&w, span);
    let b = effective_width(&w.particles.positions, s.radius, s.layers, -0.5 * span, 0.5 * span);
    // The beam has failed when its ends over the supports are no longer joined.
    let end = |outside: &dyn Fn(Real) -> bool| -> Vec<usize> {
        (0..w.particles.len()).filter(|&i| outside(w.particles.positions[i].x)).collect()
    };
    let (left, right) = (end(&|x| x <= -0.5 * span), end(&|x| x >= 0.5 * span));
    start_test(stepper);
    let loaded = load_until_failure(&mut w, stepper, -Vec3::Z, 0.2 * span, Some((&left, &right)))?;
    let parted = loaded.parted;
    let hist = load_cell(&loaded.curve, parted.unwrap_or_else(|| peak_travel(&loaded.curve)) / s.speed, w.params.dt);
    let peak = hist.iter().map(|p| p.1).fold(0.0, Real::max);
    let k = elastic_slope(&hist, peak, loaded.first_break);
    let result = TestResult {
        strength: 3.0 * peak * span / (2.0 * b * h * h),
        modulus: k * span.powi(3) / (4.0 * b * h.powi(3)),
        peak_force: peak,
        width: b,
        elements: w.particles.len(),
        steps: w.steps,
        tool_speed: s.speed,
        failure_travel: parted.unwrap_or(0.0),
    };
    Ok((result, hist))
}

/// Uniaxial compression of a prism (length 2b along x, width b, thickness h) between rigid
/// platens, one fixed and one moving at `speed`. σ_c = F_max / (b h); E = k L / (b h), with b
/// the prism's [`effective_width`].
pub fn uniaxial_compression(
    bonds: BondParameters,
    s: &Specimen,
    stepper: &mut dyn Stepper,
) -> Result<TestResult, StepperError> {
    Ok(uniaxial_compression_curve(bonds, s, stepper)?.0)
}

/// [`uniaxial_compression`] with its curve (platen travel, m; force, N).
pub fn uniaxial_compression_curve(
    bonds: BondParameters,
    s: &Specimen,
    stepper: &mut dyn Stepper,
) -> Result<(TestResult, Vec<(Real, Real)>), StepperError> {
    let h = s.thickness();
    let b = s.width_ratio * h;
    let length = 2.0 * b;
    let mut w = world_for(bonds);
    let sites = hcp_block(length, b, s.radius, s.layers);
    add_bonded_sites(
        &mut w.particles,
        &mut w.bonds,
        &sites,
        s.radius,
        s.layers,
        s.density,
        0.0,
        Vec3::new(0.0, -0.5 * b, 0.0),
        0,
    );
    let (x_lo, x_hi) =
        w.particles.positions.iter().fold((Real::INFINITY, Real::NEG_INFINITY), |(a, c), p| (a.min(p.x), c.max(p.x)));
    let plate = Vec3::new(0.5 * h, b, 2.0 * h);
    let mesh = shapes::cuboid(Vec3::ZERO, plate);
    let gap = 0.05 * s.radius;
    let moving = Vec3::new(x_hi + s.radius + plate.x + gap, 0.0, 0.5 * h);
    let motion = Motion::Tow { velocity: Vec3::new(-s.speed, 0.0, 0.0), start: 0.0, ramp: 0.002 };
    w.structures.push(Structure::new("platen", mesh.clone(), moving, motion, 0.0));
    w.structures.push(Structure::new(
        "anvil",
        mesh,
        Vec3::new(x_lo - s.radius - plate.x - gap, 0.0, 0.5 * h),
        Motion::Fixed,
        0.0,
    ));
    w.params.dt = 0.2 * w.critical_time_step();
    w.params.background_damping = quasi_static_damping(&w, length);
    let width =
        effective_width(&w.particles.positions, s.radius, s.layers, x_lo + 2.0 * s.radius, x_hi - 2.0 * s.radius);
    start_test(stepper);
    let loaded = load_until_failure(&mut w, stepper, -Vec3::X, 0.1 * length, None)?;
    let hist = load_cell(&loaded.curve, peak_travel(&loaded.curve) / s.speed, w.params.dt);
    let peak = hist.iter().map(|p| p.1).fold(0.0, Real::max);
    let k = elastic_slope(&hist, peak, loaded.first_break);
    let area = width * h;
    let result = TestResult {
        strength: peak / area,
        modulus: k * (x_hi - x_lo + 2.0 * s.radius) / area,
        peak_force: peak,
        width,
        elements: w.particles.len(),
        steps: w.steps,
        tool_speed: s.speed,
        failure_travel: 0.0,
    };
    Ok((result, hist))
}

/// Mass-proportional damping c = 0.05 ω of the specimen's fundamental mode (a bar of length L:
/// ω ≈ π/L √(E/ρ)): it calms the ringing of a slow test while its drag stays below 1 % of the
/// failure load (the quasi-static check halves the speed and compares).
fn quasi_static_damping(w: &World, length: Real) -> Real {
    let e = w.bond_parameters.modulus;
    let rho = w.particles.masses.first().copied().unwrap_or(1.0) / w.particles.volumes.first().copied().unwrap_or(1.0);
    0.05 * std::f64::consts::PI / length * (e / rho).sqrt()
}

/// Which way the tool presses the tip of an in-situ cantilever.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Loading {
    /// From above: the top face of the root in tension.
    Down,
    /// From below: the bottom face of the root in tension.
    Up,
}

/// A world with gravity and still water of the specimen's density (the in-situ tests).
fn floating_world(bonds: BondParameters, s: &Specimen) -> World {
    let mut w = world_for(bonds);
    w.params.gravity = Vec3::new(0.0, 0.0, -crate::math::GRAVITY);
    w.water = Some(crate::water::Water { density: s.water_density, ..Default::default() });
    w
}

/// Adds the sites of an HCP sheet of `length` × `width` from `origin` (x, y) that `keep`
/// accepts, floating at its Archimedes draft; returns the bottom of the sheet, m.
fn floating_sheet(
    w: &mut World,
    s: &Specimen,
    origin: (Real, Real),
    size: (Real, Real),
    keep: impl Fn(Vec3) -> bool,
) -> Real {
    let h = s.thickness();
    let bottom = -s.density / s.water_density * h;
    let offset = Vec3::new(origin.0, origin.1, bottom);
    let sites: Vec<Vec3> =
        hcp_block(size.0, size.1, s.radius, s.layers).into_iter().filter(|&p| keep(p + offset)).collect();
    add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, s.radius, s.layers, s.density, 0.0, offset, 0);
    bottom
}

/// A rigid cylinder along y of radius `r` and half-length `half`, centred at `at`.
fn roller_along_y(r: Real, half: Real) -> crate::structures::mesh::TriMesh {
    let mut m = shapes::cylinder(2.0 * r, -half, half, 48);
    for v in m.vertices.iter_mut() {
        *v = Vec3::new(v.x, v.z, v.y);
    }
    crate::structures::mesh::TriMesh::from_indexed(m.vertices, m.triangles).0
}

/// Lets a floating specimen settle with its tools parked, s.
const IN_SITU_SETTLE: Real = 0.2;

/// The plate test's load: ramped over PLATE_RAMP s, then held for at least PLATE_HOLD.0 s and
/// until the deflection, sampled every PLATE_SAMPLE s, has stayed within PLATE_STEADY of its
/// mean for PLATE_WINDOW s (at most PLATE_HOLD.1 s); that mean is the deflection. The damping
/// (1.4 √(k/(ρh)), mass-proportional) takes every mode down as e^(−0.7 √(k/(ρh)) t): at
/// h = 0.03 m, 13 /s, so that the sag is steady to 1e-4 about 0.4 s into the hold.
const PLATE_RAMP: Real = 0.5;
const PLATE_HOLD: (Real, Real) = (0.2, 1.0);
const PLATE_SAMPLE: Real = 0.01;
const PLATE_WINDOW: Real = 0.1;
const PLATE_STEADY: Real = 1e-4;

/// The in-situ cantilever (ITTC practice, docs/calibration.md): a beam of length L =
/// cantilever_ratio·h and width b = width_ratio·h cut free on three sides in the floating sheet,
/// its root joined to a floating sheet that is frozen to the tank 3h beyond the root, and a
/// rigid tool pressing its tip down or up at the speed set by `loading_time`.
/// σ_f = 6 F_max L / (b h²); E from the tip stiffness k of the linear part, E = 4 k L³/(b h³)
/// (apparent: the water's restoring force and the root's rotation are in it, as in a basin).
/// `water: false` runs the same beam in air without gravity (for the elastic check).
pub fn in_situ_cantilever(
    bonds: BondParameters,
    s: &Specimen,
    loading: Loading,
    water: bool,
    stepper: &mut dyn Stepper,
) -> Result<(TestResult, Vec<(Real, Real)>), StepperError> {
    in_situ_cantilever_from(bonds, s, loading, water, None, stepper)
}

/// [`in_situ_cantilever`], trying `speed` first where one is given (m/s, that of an earlier
/// test of the same beam, scaled to these bonds by [`speed_for`]).
fn in_situ_cantilever_from(
    bonds: BondParameters,
    s: &Specimen,
    loading: Loading,
    water: bool,
    speed: Option<Real>,
    stepper: &mut dyn Stepper,
) -> Result<(TestResult, Vec<(Real, Real)>), StepperError> {
    // A first run at the speed of the elastic estimate; the lattice is softer and stronger than
    // that estimate, so the speed is rescaled once to break the beam in `loading_time`.
    let h = s.thickness();
    let length = s.cantilever_ratio * h;
    let w_fail = 2.0 * bonds.normal_strength * length * length / (3.0 * bonds.modulus * h);
    let mut speed = speed.filter(|v| *v > 0.0).unwrap_or(w_fail / s.loading_time);
    for _ in 0..3 {
        let (result, hist) = cantilever_at(bonds, s, loading, water, speed, stepper)?;
        // The time to failure: to the tip's parting from the root, else to the peak.
        let travel = if result.failure_travel > 0.0 { result.failure_travel } else { peak_travel(&hist) };
        let took = travel / speed;
        if (took / s.loading_time - 1.0).abs() <= 0.25 || took <= 0.0 {
            return Ok((result, hist));
        }
        speed *= took / s.loading_time;
    }
    cantilever_at(bonds, s, loading, water, speed, stepper)
}

/// An in-situ cantilever beam ready to load: its world (the root sheet's far edges clamped),
/// the bottom of the sheet, m, and the beam's [`effective_width`], m.
fn cantilever_beam(bonds: BondParameters, s: &Specimen, water: bool) -> (World, Real, Real) {
    let h = s.thickness();
    let (length, b, root) = (s.cantilever_ratio * h, s.width_ratio * h, 3.0 * h);
    let mut w = if water { floating_world(bonds, s) } else { world_for(bonds) };
    let r = s.radius;
    let half_sheet = 0.5 * b + root;
    // The beam, with a row of elements beyond x = L for the tool to bear on.
    let bottom = floating_sheet(&mut w, s, (-root, -half_sheet), (root + length + 2.0 * r, 2.0 * half_sheet), |p| {
        p.x <= 0.0 || p.y.abs() + r <= 0.5 * b
    });
    for i in 0..w.particles.len() {
        let p = w.particles.positions[i];
        if p.x < -root + 2.5 * r || p.y.abs() > half_sheet - 2.5 * r {
            w.particles.kinds[i] = crate::particles::ParticleKind::Clamped;
        }
    }
    let width = effective_width(&w.particles.positions, r, s.layers, r, length);
    (w, bottom, width)
}

/// One in-situ cantilever test at tool speed `speed`, m/s (its travel is limited to three
/// `loading_time`s at that speed plus h/2).
pub fn cantilever_at(
    bonds: BondParameters,
    s: &Specimen,
    loading: Loading,
    water: bool,
    speed: Real,
    stepper: &mut dyn Stepper,
) -> Result<(TestResult, Vec<(Real, Real)>), StepperError> {
    let h = s.thickness();
    let length = s.cantilever_ratio * h;
    let (mut w, bottom, b) = cantilever_beam(bonds, s, water);
    let r = s.radius;
    let tool_r = 0.25 * h;
    let (z, dir) = match loading {
        Loading::Down => (bottom + h + tool_r + 0.02 * r, -Vec3::Z),
        Loading::Up => (bottom - tool_r - 0.02 * r, Vec3::Z),
    };
    let start = if water { IN_SITU_SETTLE } else { 0.0 };
    let motion = Motion::Tow { velocity: dir * speed, start, ramp: 0.1 * s.loading_time };
    w.structures.push(Structure::new(
        "tool",
        roller_along_y(tool_r, 0.6 * s.width_ratio * h + r),
        Vec3::new(length, 0.0, z),
        motion,
        0.0,
    ));
    w.params.dt = 0.2 * w.critical_time_step();
    if !water {
        // In air nothing but the bonds' dashpots calms the beam: as the tests in air do.
        w.params.background_damping = quasi_static_damping(&w, length);
    }
    start_test(stepper);
    if water {
        let settle = (IN_SITU_SETTLE / w.params.dt).ceil() as u64;
        stepper.advance(&mut w, settle, &mut [])?;
        // The tip is chosen where the settled beam lies.
        stepper.sync(&mut w)?;
    }
    // The beam has failed when its tip is no longer joined to the clamped sheet.
    let tip: Vec<usize> = (0..w.particles.len()).filter(|&i| w.particles.positions[i].x >= length - r).collect();
    let clamped: Vec<usize> =
        (0..w.particles.len()).filter(|&i| w.particles.kinds[i] == crate::particles::ParticleKind::Clamped).collect();
    let travel = 3.0 * speed * s.loading_time + 0.5 * h;
    let loaded = load_until_failure(&mut w, stepper, dir, travel, Some((&tip, &clamped)))?;
    let parted = loaded.parted;
    // The tool rattles on the tip once bonds fail (the beam rings, the tip leaves the tool and
    // is struck again): single samples then peak at several times the beam's load. The tool's
    // speed is set to break the beam in its loading time, and the load cell's response is
    // taken of that.
    let hist = load_cell(&loaded.curve, s.loading_time, w.params.dt);
    let peak = hist.iter().map(|p| p.1).fold(0.0, Real::max);
    let k = elastic_slope(&hist, peak, loaded.first_break);
    let result = TestResult {
        strength: 6.0 * peak * length / (b * h * h),
        modulus: 4.0 * k * length.powi(3) / (b * h.powi(3)),
        peak_force: peak,
        width: b,
        elements: w.particles.len(),
        steps: w.steps,
        tool_speed: speed,
        failure_travel: parted.unwrap_or(0.0),
    };
    Ok((result, hist))
}

/// The static tip deflection of the in-situ cantilever in air (no gravity, quasi-static
/// damping) under a tip load `load`, N, spread over the elements within R of x = L; returns
/// (deflection, m; the beam's [`effective_width`], m). With bonds that do not break, it is the
/// Euler–Bernoulli check of the beam: w = P L³ / (3 E I), I = b h³ / 12.
pub fn cantilever_deflection(
    bonds: BondParameters,
    s: &Specimen,
    load: Real,
    stepper: &mut dyn Stepper,
) -> Result<(Real, Real), StepperError> {
    let h = s.thickness();
    let length = s.cantilever_ratio * h;
    let (mut w, _, b) = cantilever_beam(bonds, s, false);
    let tip: Vec<usize> =
        (0..w.particles.len()).filter(|&i| (w.particles.positions[i].x - length).abs() <= s.radius).collect();
    let z0: Vec<Real> = tip.iter().map(|&i| w.particles.positions[i].z).collect();
    for &i in &tip {
        w.particles.external_forces[i] = Vec3::new(0.0, 0.0, -load / tip.len() as Real);
    }
    // Critically damp the beam's first bending mode, ω₁ = 3.52/L² √(E I/(ρ A)) for a
    // continuum beam of E_p, and run for 5 of its periods. The lattice beam is softer than
    // that continuum (ω a little lower, overdamped): its slow mode still decays as e^(−ω₁t/2),
    // to e^(−15) in that time.
    let rho = s.density;
    let omega = 3.52 / (length * length) * (bonds.modulus * h * h / (12.0 * rho)).sqrt();
    w.params.background_damping = 2.0 * omega;
    w.params.dt = 0.2 * w.critical_time_step();
    let periods = 5.0 * 2.0 * std::f64::consts::PI / omega;
    start_test(stepper);
    let steps = (periods / w.params.dt).ceil() as u64;
    stepper.advance(&mut w, steps, &mut [])?;
    stepper.sync(&mut w)?;
    let sag = tip.iter().zip(&z0).map(|(&i, z)| z - w.particles.positions[i].z).sum::<Real>() / tip.len() as Real;
    Ok((sag, b))
}

/// Result of a plate-deflection test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlateResult {
    /// Load on the sheet, N.
    pub load: Real,
    /// Deflection under the load, m.
    pub deflection: Real,
    /// Flexural rigidity D = (P / 8w)² / (ρ_w g), N·m.
    pub rigidity: Real,
    /// E = 12 (1 − ν²) D / h³, Pa.
    pub modulus: Real,
    /// l_c = (D / ρ_w g)^¼, m.
    pub characteristic_length: Real,
    pub elements: usize,
    pub steps: u64,
    /// Bonds that failed under the load (none in a test that stayed elastic).
    #[serde(default)]
    pub bonds_broken: usize,
}

/// The plate-deflection test: a small vertical load P on a patch (radius 0.1 l_c) at the centre
/// of a free floating square sheet 6 l_c wide (l_c estimated from the element modulus), ramped
/// over 0.5 s and held until steady (PLATE_HOLD); the deflection w under the load, against the
/// settled sheet, gives the rigidity through Hertz's solution for a point load on a plate on an
/// elastic foundation, w = P / (8 √(D k)), k = ρ_w g. P is chosen so that w ≈ h/10.
/// Quasi-static: mass-proportional damping at the foundation's frequency √(k/(ρ h)) (it changes
/// no equilibrium). Returns the result and the history (time, deflection).
pub fn plate_deflection(
    bonds: BondParameters,
    s: &Specimen,
    stepper: &mut dyn Stepper,
) -> Result<(PlateResult, Vec<(Real, Real)>), StepperError> {
    let h = s.thickness();
    let k = s.water_density * crate::math::GRAVITY;
    let nu = bonds.poisson;
    let d_estimate = bonds.modulus * h.powi(3) / (12.0 * (1.0 - nu * nu));
    let lc = (d_estimate / k).powf(0.25);
    let half = 3.0 * lc;
    let mut w = floating_world(bonds, s);
    floating_sheet(&mut w, s, (-half, -half), (2.0 * half, 2.0 * half), |_| true);
    // The lattice is not centred on the origin: load the patch around the sheet's centre.
    let n = w.particles.len() as Real;
    let centre = w.particles.positions.iter().fold(Vec3::ZERO, |a, p| a + *p) / n;
    let patch_r = (0.1 * lc).max(1.5 * s.radius);
    let patch: Vec<usize> = (0..w.particles.len())
        .filter(|&i| {
            let d = w.particles.positions[i] - centre;
            (d.x * d.x + d.y * d.y).sqrt() <= patch_r
        })
        .collect();
    let load = 0.1 * h * 8.0 * (d_estimate * k).sqrt();
    let omega = (k / (s.density * h)).sqrt();
    w.params.background_damping = 1.4 * omega;
    w.params.dt = 0.2 * w.critical_time_step();
    let dt = w.params.dt;
    let steps = |t: Real| (t / dt).ceil() as u64;
    start_test(stepper);
    stepper.advance(&mut w, steps(IN_SITU_SETTLE), &mut [])?;
    stepper.sync(&mut w)?;
    let z0: Vec<Real> = patch.iter().map(|&i| w.particles.positions[i].z).collect();
    let sag = |w: &World| {
        patch.iter().zip(&z0).map(|(&i, z)| z - w.particles.positions[i].z).sum::<Real>() / z0.len() as Real
    };
    let mut history = Vec::new();
    let t0 = w.time;
    let chunk = steps(PLATE_SAMPLE);
    let window = (PLATE_WINDOW / PLATE_SAMPLE).round() as usize;
    let steady = |history: &[(Real, Real)]| {
        let last = &history[history.len().saturating_sub(window)..];
        let (low, high) = last.iter().fold((Real::INFINITY, Real::NEG_INFINITY), |(l, h), p| (l.min(p.1), h.max(p.1)));
        let mean = last.iter().map(|p| p.1).sum::<Real>() / last.len().max(1) as Real;
        (last.len() == window && high - low <= PLATE_STEADY * mean.abs(), mean)
    };
    let deflection = loop {
        let f = load * ((w.time - t0) / PLATE_RAMP).min(1.0);
        edit_world(stepper, &mut w, &mut |w| {
            for &i in &patch {
                w.particles.external_forces[i] = Vec3::new(0.0, 0.0, -f / patch.len() as Real);
            }
        })?;
        stepper.advance(&mut w, chunk, &mut [])?;
        stepper.sync(&mut w)?;
        let held = w.time - t0 - PLATE_RAMP;
        history.push((w.time - t0, sag(&w)));
        let (is_steady, mean) = steady(&history);
        if held >= PLATE_HOLD.0 && (is_steady || held >= PLATE_HOLD.1) {
            break mean;
        }
    };
    let rigidity = (load / (8.0 * deflection)).powi(2) / k;
    let result = PlateResult {
        load,
        deflection,
        rigidity,
        modulus: 12.0 * (1.0 - nu * nu) * rigidity / h.powi(3),
        characteristic_length: (rigidity / k).powf(0.25),
        elements: w.particles.len(),
        steps: w.steps,
        bonds_broken: w.broken,
    };
    Ok((result, history))
}

/// What the calibration should reproduce, Pa.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    pub flexural: Option<Real>,
    pub compressive: Option<Real>,
    pub modulus: Option<Real>,
}

/// One iteration of the calibration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    pub bonds: BondParameters,
    /// The flexural test of the method (three-point bending or the in-situ cantilever).
    pub bending: TestResult,
    pub compression: Option<TestResult>,
    /// The plate-deflection test (cantilever method, when a modulus is asked for).
    pub plate: Option<PlateResult>,
}

impl Iteration {
    /// The modulus the method measures, Pa: the plate test's, else the bending slope's.
    pub fn modulus(&self) -> Real {
        self.plate.map_or(self.bending.modulus, |p| p.modulus)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub bonds: BondParameters,
    pub bending: TestResult,
    pub compression: Option<TestResult>,
    pub plate: Option<PlateResult>,
    pub iterations: Vec<Iteration>,
    pub converged: bool,
}

/// Runs the virtual tests once with the given micro parameters: the method's flexural test,
/// and the compression and plate tests when asked for (the plate test only with the cantilever
/// method; three-point bending gives its own modulus).
pub fn evaluate(
    bonds: BondParameters,
    s: &Specimen,
    compression: bool,
    plate: bool,
    stepper: &mut dyn Stepper,
) -> Result<Iteration, StepperError> {
    evaluate_reusing(bonds, s, compression, plate, None, stepper, &mut |_| {})
}

/// The tool speed that breaks a cantilever with `bonds` in the time `speed` broke it with
/// `before`: the deflection at failure goes as σ_b / E_p (w = 2 σ L² / (3 E h) for a beam),
/// so the speed is scaled by that ratio. An iteration's test then needs one run, where the
/// elastic estimate's is about three times too slow and takes a second.
fn speed_for(speed: Real, before: &BondParameters, bonds: &BondParameters) -> Real {
    speed * (bonds.normal_strength / before.normal_strength) * (before.modulus / bonds.modulus)
}

/// [`evaluate`], taking the plate test from `earlier` when it ran with the same element
/// modulus and no bond failed in it: the test then stayed elastic, and the bond strengths,
/// the only thing that differs, enter the step only through failure, so a rerun would give
/// the same bits. An in-situ cantilever starts at `earlier`'s speed, scaled ([`speed_for`]).
fn evaluate_reusing(
    bonds: BondParameters,
    s: &Specimen,
    compression: bool,
    plate: bool,
    earlier: Option<&Iteration>,
    stepper: &mut dyn Stepper,
    report: &mut dyn FnMut(Report),
) -> Result<Iteration, StepperError> {
    let bending = match s.method {
        Method::ThreePoint => three_point_bending(bonds, s, stepper)?,
        Method::Cantilever => {
            let first = earlier.map(|e| speed_for(e.bending.tool_speed, &e.bonds, &bonds));
            in_situ_cantilever_from(bonds, s, Loading::Down, true, first, stepper)?.0
        }
    };
    report(Report::Test { name: s.method.flexural_test(), strength: Some(bending.strength), modulus: bending.modulus });
    let compression = if compression { Some(uniaxial_compression(bonds, s, stepper)?) } else { None };
    if let Some(c) = compression {
        report(Report::Test { name: "uniaxial compression", strength: Some(c.strength), modulus: c.modulus });
    }
    let reusable = earlier
        .filter(|e| {
            BondParameters { normal_strength: 0.0, shear_strength: 0.0, ..e.bonds }
                == BondParameters { normal_strength: 0.0, shear_strength: 0.0, ..bonds }
        })
        .and_then(|e| e.plate)
        .filter(|p| p.bonds_broken == 0);
    let plate = match (plate && s.method == Method::Cantilever, reusable) {
        (false, _) => None,
        (true, Some(p)) => Some(p),
        (true, None) => {
            report(Report::Starting { name: "plate deflection" });
            let p = plate_deflection(bonds, s, stepper)?.0;
            report(Report::Test { name: "plate deflection", strength: None, modulus: p.modulus });
            Some(p)
        }
    };
    Ok(Iteration { bonds, bending, compression, plate })
}

/// What a calibration says as it goes, for a caller's progress: the plate test alone may take
/// an hour at the case's resolution.
#[derive(Clone, Copy, Debug)]
pub enum Report<'a> {
    /// A test is about to run (said of the plate test, the long one).
    Starting { name: &'static str },
    /// A virtual test finished: the strength (Pa) and modulus (Pa) it measured.
    Test { name: &'static str, strength: Option<Real>, modulus: Real },
    /// An iteration finished (numbered from 1).
    Iteration { number: usize, iteration: &'a Iteration },
}

/// Iterates the bond strengths (and E_p when a modulus is asked for) until the virtual tests
/// hit the targets within `tolerance` (relative). The strengths of a quasi-static test scale
/// about linearly with the bond strength, so a step is a secant update through the origin
/// until two tests bracket the target, and false position inside the bracket from then on
/// ([`next_strength`]).
/// With both strengths given, σ_b^n follows σ_f and σ_b^s follows σ_c; with one of them,
/// σ_b^n = σ_b^s follow it together; E_p ← E_p E_target / E (bending slope).
pub fn calibrate(
    start: BondParameters,
    s: &Specimen,
    t: &Targets,
    tolerance: Real,
    max_iterations: u32,
    stepper: &mut dyn Stepper,
) -> Result<Calibration, StepperError> {
    calibrate_reporting(start, s, t, tolerance, max_iterations, stepper, &mut |_| {})
}

/// [`calibrate`], telling `report` of every test and iteration as it finishes.
pub fn calibrate_reporting(
    start: BondParameters,
    s: &Specimen,
    t: &Targets,
    tolerance: Real,
    max_iterations: u32,
    stepper: &mut dyn Stepper,
    report: &mut dyn FnMut(Report),
) -> Result<Calibration, StepperError> {
    assert!(t.flexural.is_some() || t.compressive.is_some(), "a strength target is required");
    let mut bonds = start;
    let both = t.flexural.is_some() && t.compressive.is_some();
    if !both {
        bonds.shear_strength = bonds.normal_strength;
    }
    let mut iterations = Vec::new();
    loop {
        let compression = t.compressive.is_some();
        let it = evaluate_reusing(bonds, s, compression, t.modulus.is_some(), iterations.last(), stepper, report)?;
        iterations.push(it);
        report(Report::Iteration { number: iterations.len(), iteration: &it });
        let miss = |got: Real, want: Real| (got / want - 1.0).abs();
        let flexural = t.flexural.map(|f| (it.bending.strength, f));
        let compressive = t.compressive.zip(it.compression).map(|(c, r)| (r.strength, c));
        let mut ok = [flexural, compressive].iter().flatten().all(|&(got, want)| miss(got, want) <= tolerance);
        if let Some(e) = t.modulus {
            ok &= miss(it.modulus(), e) <= tolerance;
        }
        if ok || iterations.len() as u32 >= max_iterations {
            return Ok(Calibration {
                bonds,
                bending: it.bending,
                compression: it.compression,
                plate: it.plate,
                iterations,
                converged: ok,
            });
        }
        // E_p moves only while E misses its target, so that once it is met the plate test
        // (the dearest of them) is not run again.
        if let Some(e) = t.modulus
            && it.modulus() > 0.0
            && miss(it.modulus(), e) > tolerance
        {
            bonds.modulus *= e / it.modulus();
        }
        // The iterations whose tests ran with the element modulus the next one will have.
        let alike: Vec<&Iteration> = iterations.iter().filter(|i| i.bonds.modulus == bonds.modulus).collect();
        let flexural_points: Vec<(Real, Real)> =
            alike.iter().map(|i| (i.bonds.normal_strength, i.bending.strength)).collect();
        let compressive_points: Vec<(Real, Real)> =
            alike.iter().filter_map(|i| Some((i.bonds.shear_strength, i.compression?.strength))).collect();
        match (flexural, compressive) {
            (Some((got, want)), Some((got_c, want_c))) => {
                bonds.normal_strength = next_strength(&flexural_points, bonds.normal_strength, got, want);
                bonds.shear_strength = next_strength(&compressive_points, bonds.shear_strength, got_c, want_c);
            }
            (Some((got, want)), None) => {
                bonds.normal_strength = next_strength(&flexural_points, bonds.normal_strength, got, want);
                bonds.shear_strength = bonds.normal_strength;
            }
            (None, Some((got, want))) => {
                bonds.normal_strength = next_strength(&compressive_points, bonds.normal_strength, got, want);
                bonds.shear_strength = bonds.normal_strength;
            }
            (None, None) => unreachable!("asserted above"),
        }
    }
}

/// The next bond strength for a target strength `want`, from the last one `now` (which gave
/// `got`) and the (bond strength, measured strength) `points` of the tests at the same element
/// modulus. Where two of them bracket the target, by false position between the closest pair:
/// a virtual test scatters by a few per cent from one bond strength to the next (the failure
/// sequence changes), and its strength is not quite proportional to the bonds' (the water's
/// restoring force in the in-situ cantilever), so the secant through the origin can step over
/// the target and back for ever; within a bracket the steps stay inside it. Without one, the
/// secant through the origin, as a quasi-static test's strength scales with the bonds'.
fn next_strength(points: &[(Real, Real)], now: Real, got: Real, want: Real) -> Real {
    let below = points.iter().filter(|p| p.1 < want).max_by(|a, b| a.0.total_cmp(&b.0));
    let above = points.iter().filter(|p| p.1 >= want).min_by(|a, b| a.0.total_cmp(&b.0));
    match (below, above) {
        (Some(lo), Some(hi)) if hi.0 > lo.0 => lo.0 + (want - lo.1) * (hi.0 - lo.0) / (hi.1 - lo.1),
        _ => now * want / got.max(1e-9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stepper::CpuStepper;

    fn bonds(strength: Real) -> BondParameters {
        BondParameters {
            modulus: 7.5e6,
            poisson: 0.3,
            normal_strength: strength,
            shear_strength: strength,
            friction: 0.2,
            radius_multiplier: 1.0,
            damping_ratio: 0.05,
        }
    }

    fn small() -> Specimen {
        Specimen { span_ratio: 6.0, width_ratio: 1.5, method: Method::ThreePoint, ..Specimen::new(0.008, 3) }
    }

    #[test]
    fn false_position_converges_where_the_secant_through_the_origin_steps_over_the_target() {
        // A test whose strength is 4 σ_b − 60 (kPa) with a scatter of ±1 %: the target 30 kPa
        // needs σ_b = 22.5 kPa, where the curve is three times as steep as the secant through
        // the origin, so that secant alone steps over the target farther each time.
        let test = |sb: Real, k: usize| (4.0 * sb - 60.0) * (1.0 + 0.01 * if k.is_multiple_of(2) { 1.0 } else { -1.0 });
        let run = |bracketing: bool| {
            let (mut sb, mut points) = (30.0, Vec::new());
            for k in 0..8 {
                let got = test(sb, k);
                if (got / 30.0 - 1.0).abs() <= 0.03 {
                    return Some(k + 1);
                }
                points.push((sb, got));
                sb = if bracketing { next_strength(&points, sb, got, 30.0) } else { sb * 30.0 / got };
            }
            None
        };
        assert_eq!(run(false), None, "the secant through the origin should not converge here");
        let iterations = run(true).expect("false position converges");
        assert!(iterations <= 5, "{iterations} iterations");
        // One point, or two on one side: the secant through the origin.
        assert_eq!(next_strength(&[(20.0, 40.0)], 20.0, 40.0, 30.0), 15.0);
        assert_eq!(next_strength(&[(20.0, 40.0), (25.0, 50.0)], 25.0, 50.0, 30.0), 15.0);
        // A bracket: between its closest pair.
        let between = next_strength(&[(10.0, 20.0), (15.0, 25.0), (25.0, 45.0), (30.0, 55.0)], 30.0, 55.0, 30.0);
        assert!((between - 17.5).abs() < 1e-12, "{between}");
    }

    /// Three-point bending at 2 layers fails progressively: after the first bonds break at
    /// mid-span the beam carries about 2.5 N until its ends part. Every bond that breaks sets
    /// it ringing, and single samples of the tool's force then reach 3.44 N, 1.36 times the
    /// force of the loading's last quarter; σ_f was taken of those (27.5 kPa, at every tool
    /// speed from 2.5 to 5 mm/s). Read through the load cell it is 21.3 kPa, 1.06 times.
    #[test]
    fn three_point_bending_reads_the_beams_load_not_its_ringing() {
        let s = Specimen { method: Method::ThreePoint, ..Specimen::new(crate::lattice::radius_for_layers(0.03, 2), 2) };
        let b = BondParameters { modulus: 1.4901e6, ..bonds(17.5e3) };
        let (r, hist) = three_point_bending_curve(b, &s, &mut CpuStepper).unwrap();
        assert!(r.failure_travel > 0.0, "the beam did not part: {r:?}");
        let last: Vec<Real> = hist.iter().filter(|p| p.0 >= 0.75 * r.failure_travel).map(|p| p.1).collect();
        let carried = last.iter().sum::<Real>() / last.len() as Real;
        eprintln!("peak {:.3} N, carried {carried:.3} N, σ_f {:.0} Pa", r.peak_force, r.strength);
        assert!(r.peak_force <= 1.15 * carried, "peak {} N against {carried} N carried", r.peak_force);
        // The peak is still the beam's: above what it carried at the end.
        assert!(r.peak_force > carried);
    }

    #[test]
    fn the_elastic_slope_ends_where_the_first_bond_breaks() {
        // Linear at 1000 N/m to 5 N at 5 mm, where the first bond breaks (half the peak), then
        // dips to 2 N and climbs at 500 N/m to the 10 N peak at 15 mm, as the 4-layer beam.
        let mut h: Curve = (0..=50).map(|i| (i as Real * 1e-4, i as Real * 0.1)).collect();
        h.push((5.1e-3, 2.0));
        h.extend((0..=100).map(|i| (5.0e-3 + i as Real * 1e-4, 5.0 + i as Real * 0.05)));
        let k = elastic_slope(&h, 10.0, Some(5.05e-3));
        assert!((k / 1000.0 - 1.0).abs() < 1e-9, "{k} N/m");
        // Through the break, the band takes in the dip and the softened beam.
        assert!(elastic_slope(&h, 10.0, None) < 900.0);
        // A first break below the band leaves too few samples: all before the peak count.
        assert_eq!(elastic_slope(&h, 10.0, Some(1e-4)), elastic_slope(&h, 10.0, None));
    }

    #[test]
    fn strengths_scale_linearly_with_bond_strength() {
        let s = small();
        let a = evaluate(bonds(40e3), &s, true, false, &mut CpuStepper).unwrap();
        let b = evaluate(bonds(80e3), &s, true, false, &mut CpuStepper).unwrap();
        let ratio_f = b.bending.strength / a.bending.strength;
        let ratio_c = b.compression.unwrap().strength / a.compression.unwrap().strength;
        eprintln!(
            "bending {:.0} → {:.0} Pa, compression {:.0} → {:.0} Pa",
            a.bending.strength,
            b.bending.strength,
            a.compression.unwrap().strength,
            b.compression.unwrap().strength
        );
        assert!((ratio_f / 2.0 - 1.0).abs() < 0.05, "bending ratio {ratio_f}");
        assert!((ratio_c / 2.0 - 1.0).abs() < 0.05, "compression ratio {ratio_c}");
    }

    #[test]
    fn calibration_hits_a_flexural_target() {
        let s = small();
        let c = calibrate(
            bonds(60e3),
            &s,
            &Targets { flexural: Some(30e3), compressive: None, modulus: None },
            0.03,
            6,
            &mut CpuStepper,
        )
        .unwrap();
        assert!(c.converged, "{:?}", c.iterations.iter().map(|i| i.bending.strength).collect::<Vec<_>>());
        assert!((c.bending.strength / 30e3 - 1.0).abs() <= 0.03);
        assert!(c.iterations.len() <= 4);
    }

    #[test]
    fn calibration_hits_a_compressive_target_alone_with_equal_bond_strengths() {
        let s = small();
        let t = Targets { flexural: None, compressive: Some(40e3), modulus: None };
        let c = calibrate(bonds(60e3), &s, &t, 0.03, 6, &mut CpuStepper).unwrap();
        let sigma_c = c.compression.unwrap().strength;
        assert!(c.converged && (sigma_c / 40e3 - 1.0).abs() <= 0.03, "σ_c {sigma_c}");
        assert_eq!(c.bonds.normal_strength, c.bonds.shear_strength);
        assert!(c.iterations.len() <= 4);
    }

    fn soft(strength: Real) -> BondParameters {
        BondParameters { modulus: 1e6, ..bonds(strength) }
    }

    /// The 2-layer floating sheet, h = 0.03 m.
    fn two_layers() -> Specimen {
        Specimen { density: 924.0, ..Specimen::new(crate::lattice::radius_for_layers(0.03, 2), 2) }
    }

    /// The 2-layer sheet (E_p = 1 MPa, unbreakable) and its plate test, run once for the tests
    /// that need it.
    fn sheet() -> (Specimen, PlateResult) {
        static PLATE: std::sync::OnceLock<(Specimen, PlateResult)> = std::sync::OnceLock::new();
        *PLATE.get_or_init(|| {
            let s = two_layers();
            (s, plate_deflection(soft(1e12), &s, &mut CpuStepper).unwrap().0)
        })
    }

    #[test]
    fn the_plate_test_follows_hertz_on_a_stiffer_foundation() {
        // w = P / (8 √(D k)): the rigidity the test infers must not depend on the water's
        // density (the foundation stiffness k = ρ_w g), only on the sheet.
        let (s, light) = sheet();
        let (heavy, _) =
            plate_deflection(soft(1e12), &Specimen { water_density: 2070.0, ..s }, &mut CpuStepper).unwrap();
        eprintln!("plate: {light:?}\n       {heavy:?}");
        assert!((heavy.rigidity / light.rigidity - 1.0).abs() < 0.10, "{} vs {}", heavy.rigidity, light.rigidity);
        // A small load: w ≈ h/10 as designed, and the sheet stays elastic.
        assert!(light.deflection > 0.02 * 0.03 && light.deflection < 0.3 * 0.03);
        // l_c follows from D: (D/k)^¼, and the sheet spans 6 estimated l_c.
        let k = 1035.0 * crate::math::GRAVITY;
        assert!(((light.rigidity / k).powf(0.25) / light.characteristic_length - 1.0).abs() < 1e-12);
    }

    #[test]
    fn an_unbreakable_cantilever_bends_as_euler_bernoulli_with_the_plate_tests_modulus() {
        // Two independent tests of one sheet: the plate on its water foundation gives E, and a
        // long cantilever in air must then deflect as w = P L³ / (3 E I), I = b h³/12, with b
        // the width its lattice rows stand for.
        let h: Real = 0.03;
        let (s, plate) = sheet();
        let euler_bernoulli =
            |load: Real, length: Real, b: Real| load * length.powi(3) / (3.0 * plate.modulus * b * h.powi(3) / 12.0);
        let mut misses = Vec::new();
        for ratio in [12.0, 20.0] {
            let beam = Specimen { cantilever_ratio: ratio, ..s };
            let length = ratio * h;
            // A load for a deflection of about h/10.
            let load = 0.1 * h * 3.0 * plate.modulus * (2.0 * h) * h.powi(3) / 12.0 / length.powi(3);
            let (w, b) = cantilever_deflection(soft(1e12), &beam, load, &mut CpuStepper).unwrap();
            let theory = euler_bernoulli(load, length, b);
            eprintln!(
                "L/h {ratio}: w {w:.5} m, Euler–Bernoulli {theory:.5} m (E {:.3} MPa, b {b:.4} m)",
                plate.modulus / 1e6
            );
            misses.push(w / theory - 1.0);
        }
        // Shear and the root's rotation add compliance that fades as the beam gets longer
        // (Timoshenko): the long beam is the Euler–Bernoulli one.
        assert!(misses[1].abs() < misses[0].abs(), "{misses:?}");
        assert!(misses[1].abs() < 0.10, "L/h 20: {:+.1} %", 100.0 * misses[1]);
    }

    #[test]
    fn the_effective_width_counts_the_rows_a_strip_holds() {
        // A strip b = 2h wide at 2 layers: the rows of the bottom layer sit at
        // y = R (1 + √3 j), those of the second at R (1 + 1/√3 + √3 j), and those with
        // y + R ≤ 2h = 7.27 R fit: 4 and 3 rows, 3.5 √3 R = 50 mm of sheet, not 60 mm.
        let r = crate::lattice::radius_for_layers(0.03, 2);
        let sites = hcp_block(1.0, 0.06, r, 2);
        let b = effective_width(&sites, r, 2, 0.1, 0.9);
        assert!((b / (3.5 * 3f64.sqrt() * r) - 1.0).abs() < 1e-12, "{b}");
        // A wide sheet stands for its full width, to within a row.
        let wide = hcp_block(1.0, 0.5, r, 2);
        let b = effective_width(&wide, r, 2, 0.1, 0.9);
        assert!((b - 0.5).abs() < 3f64.sqrt() * r, "{b}");
    }

    /// A one-layer floating sheet (h = 0.03 m): a strength calibration on a beam of 34
    /// elements, cheaper than the two-layer sheet's. (Not the modulus calibration: at one
    /// layer the plate test's E/E_p jumps between 0.61 and 0.64 as E_p moves by 5 %, the
    /// lattice being coarse under the load, and E does not settle within 3 %.)
    fn one_layer() -> Specimen {
        let r = crate::lattice::radius_for_layers(0.03, 1);
        Specimen { density: 924.0, method: Method::Cantilever, ..Specimen::new(r, 1) }
    }

    #[test]
    fn a_cantilever_calibration_hits_its_flexural_target() {
        let s = one_layer();
        let target = 30e3;
        let t = Targets { flexural: Some(target), compressive: None, modulus: None };
        let c = calibrate(bonds(40e3), &s, &t, 0.03, 6, &mut CpuStepper).unwrap();
        let path: Vec<Real> = c.iterations.iter().map(|i| i.bending.strength).collect();
        eprintln!("cantilever calibration: σ_f {path:?}, σ_b {:.0} Pa", c.bonds.normal_strength);
        assert!(c.converged, "{path:?}");
        assert!((c.bending.strength / target - 1.0).abs() <= 0.03);
    }

    /// A bonded strip of `layers` layers, 24 R long along x, and its two ends (slots: x < 4 R,
    /// x > 20 R).
    fn strip(layers: u32) -> (World, Vec<usize>, Vec<usize>) {
        let r = 0.005;
        let mut w = world_for(bonds(1e5));
        let sites = hcp_block(24.0 * r, 8.0 * r, r, layers);
        add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, layers, 900.0, 0.0, Vec3::ZERO, 0);
        let x = |i: usize| w.particles.positions[i].x;
        let (left, right) = (
            (0..w.particles.len()).filter(|&i| x(i) < 4.0 * r).collect(),
            (0..w.particles.len()).filter(|&i| x(i) > 20.0 * r).collect(),
        );
        (w, left, right)
    }

    /// Breaks the strip's bonds across x = 12.5 R (between two columns of sites) that `pick`
    /// picks (by the layers of their two ends and the y of the bond's middle); returns how many
    /// it broke.
    fn cut(w: &mut World, pick: impl Fn(u32, u32, Real) -> bool) -> usize {
        let layers = layers_of(w);
        let mid = 12.5 * 0.005;
        let mut broke = 0;
        for k in 0..w.bonds.len() {
            let (i, j) = (w.bonds.a[k] as usize, w.bonds.b[k] as usize);
            let (p, q) = (w.particles.positions[i], w.particles.positions[j]);
            if (p.x - mid) * (q.x - mid) < 0.0 && pick(layers[i], layers[j], 0.5 * (p.y + q.y)) {
                w.bonds.intact[k] = false;
                broke += 1;
            }
        }
        broke
    }

    #[test]
    fn a_specimen_held_by_one_layer_alone_has_come_apart() {
        // Two layers, the top one's bonds across the middle broken: the halves still hang
        // together, but only through the bottom layer's elements, a hinge.
        let (mut w, left, right) = strip(2);
        let layers = layers_of(&w);
        assert_eq!(layers.iter().copied().max(), Some(1));
        assert!(!severed(&w, &layers, &left, &right), "the intact strip is one piece");
        assert!(cut(&mut w, |a, b, y| a == 1 && b == 1 && y < 4.0 * 0.005) > 0);
        assert!(!severed(&w, &layers, &left, &right), "half the top layer still joins both layers");
        assert!(cut(&mut w, |a, b, _| a == 1 && b == 1) > 0);
        assert!(joined(&w, &left, &right, |_| true), "the bottom layer still joins the halves");
        assert!(severed(&w, &layers, &left, &right), "joined through the bottom layer alone");
        // The same held by the top layer alone.
        let (mut w, left, right) = strip(3);
        let layers = layers_of(&w);
        assert!(cut(&mut w, |a, b, _| a < 2 || b < 2) > 0);
        assert!(joined(&w, &left, &right, |_| true));
        assert!(severed(&w, &layers, &left, &right), "joined through the top layer alone");
        let (mut w, left, right) = strip(3);
        assert!(cut(&mut w, |a, b, _| a != 1 || b != 1) > 0);
        assert!(joined(&w, &left, &right, |_| true));
        assert!(severed(&w, &layers, &left, &right), "joined through the middle layer alone");
        // A sheet of one layer holds as long as one bond joins its halves.
        let (mut w, left, right) = strip(1);
        let layers = layers_of(&w);
        assert!(cut(&mut w, |_, _, y| y < 3.0 * 0.005) > 0);
        assert!(!severed(&w, &layers, &left, &right), "a bond across still joins the halves");
        assert!(cut(&mut w, |_, _, _| true) > 0);
        assert!(severed(&w, &layers, &left, &right));
    }

    #[test]
    fn an_in_situ_cantilever_fails_when_its_tip_parts_from_the_root() {
        // The test ends when no intact bond joins the tip to the clamped sheet, and its peak is
        // the load before that. Counted after it, the broken beam levered against the sheet it
        // came from and jammed there: 39.1 and 31.6 kPa at tool speeds 6 % apart (these bonds),
        // the peak a spike after the rupture; up to it, 23.6 and 22.9 kPa.
        let s = Specimen { loading_time: 0.5, ..two_layers() };
        let b = BondParameters { modulus: 1.4901e6, ..bonds(17.5e3) };
        let (slow, hist) = cantilever_at(b, &s, Loading::Down, true, 4.83e-2, &mut CpuStepper).unwrap();
        let (fast, _) = cantilever_at(b, &s, Loading::Down, true, 5.11e-2, &mut CpuStepper).unwrap();
        eprintln!("σ_f {:.0} and {:.0} Pa; parted at {:.4} m", slow.strength, fast.strength, slow.failure_travel);
        assert!(slow.failure_travel > 0.0 && hist.last().unwrap().0 == slow.failure_travel, "{slow:?}");
        assert!((slow.strength / fast.strength - 1.0).abs() < 0.08, "{slow:?}\n{fast:?}");
        // It broke in about the loading time, and above the bonds' strength (the beam fails
        // progressively from its root's top face).
        assert!((slow.failure_travel / slow.tool_speed / s.loading_time - 1.0).abs() < 0.25, "{slow:?}");
        assert!(slow.strength > b.normal_strength && slow.strength < 2.0 * b.normal_strength, "{slow:?}");
    }

    #[test]
    fn a_modulus_target_fits_the_element_modulus_by_the_plate_test() {
        // The basin's route to E: the plate-deflection test on the floating sheet, with
        // E_p ← E_p E_target / E; the strengths are fitted at the same time. The beams break
        // in half a second, not one: the fit of E is what is tested here. It lands on E =
        // 1.2204 MPa, E_p = 1.4901 MPa in two iterations and σ_f in five (1.4907 MPa when the
        // plate's load was held a fixed second, the same with beams breaking in one second).
        let s = Specimen { method: Method::Cantilever, loading_time: 0.5, ..two_layers() };
        let (flexural, modulus) = (30e3, 1.2e6);
        let t = Targets { flexural: Some(flexural), compressive: None, modulus: Some(modulus) };
        let c = calibrate(soft(40e3), &s, &t, 0.03, 6, &mut CpuStepper).unwrap();
        let path: Vec<(Real, Real)> = c.iterations.iter().map(|i| (i.bending.strength, i.modulus())).collect();
        eprintln!("modulus calibration: (σ_f, E) {path:?}, E_p {:.4e} Pa", c.bonds.modulus);
        assert!(c.converged, "{path:?}");
        let plate = c.plate.expect("the cantilever method measures E by the plate test");
        assert!((plate.modulus / modulus - 1.0).abs() <= 0.03, "E {}", plate.modulus);
        assert!((c.bending.strength / flexural - 1.0).abs() <= 0.03, "σ_f {}", c.bending.strength);
        // The sheet's E is proportional to E_p (a 2-layer sheet bends at about 0.8 E_p), so
        // E_p rises from 1 MPa by about E_target / (0.8 MPa).
        let first = c.iterations[0].modulus();
        let expected = 1e6 * modulus / first;
        assert!((c.bonds.modulus / expected - 1.0).abs() < 0.05, "E_p {} against {expected}", c.bonds.modulus);
    }
}

//! Virtual material tests (SPEC §5): three-point bending and uniaxial compression of bonded
//! HCP specimens at the production resolution, in air, loaded by slow rigid tools. They map
//! the micro parameters (E_p, σ_b) to what an ice engineer measures (σ_f, σ_c, E).

use crate::bonds::BondParameters;
use crate::lattice::{add_bonded_sites, hcp_block, thickness_of};
use crate::math::{Real, Vec3};
use crate::structures::{Motion, Structure, shapes};
use crate::{ContactMaterial, EngineError, World, WorldParameters};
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
}

impl Specimen {
    pub fn new(radius: Real, layers: u32) -> Self {
        Specimen { radius, layers, span_ratio: 8.0, width_ratio: 2.0, speed: 0.005, density: 900.0 }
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
    pub elements: usize,
    pub steps: u64,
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

/// Runs the loading until the specimen has failed; returns the history of (tool displacement,
/// force on the tool along the loading direction). Failed: bonds have broken and the force has
/// stayed below 40 % of its peak while the tool moved a further quarter of its travel at the
/// peak. (A momentary dip — a bond breaking under the tool, ringing — is not a failure: the
/// loading to the peak lasts many periods of the specimen, so a quarter of it outlasts them.)
fn load_until_failure(w: &mut World, axis: Vec3, max_travel: Real) -> Result<Vec<(Real, Real)>, EngineError> {
    let mut history = Vec::new();
    let mut peak: (Real, Real) = (0.0, 0.0);
    let mut low_since: Option<Real> = None;
    let start = w.structures[0].position;
    loop {
        w.run_steps(10)?;
        let travel = (w.structures[0].position - start).dot(axis);
        let f = -w.structures[0].load.force.dot(axis);
        history.push((travel, f));
        if f > peak.1 {
            peak = (travel, f);
        }
        if w.broken > 0 && f < 0.4 * peak.1 {
            let since = *low_since.get_or_insert(travel);
            if travel - since >= 0.25 * peak.0 {
                return Ok(history);
            }
        } else {
            low_since = None;
        }
        if travel > max_travel {
            return Ok(history);
        }
    }
}

/// Slope of force against displacement between 20 % and 60 % of the peak, N/m.
fn elastic_slope(h: &[(Real, Real)], peak: Real) -> Real {
    let pts: Vec<&(Real, Real)> =
        h.iter().take_while(|p| p.1 < 0.999 * peak).filter(|p| p.1 >= 0.2 * peak && p.1 <= 0.6 * peak).collect();
    if pts.len() < 2 {
        return 0.0;
    }
    let n = pts.len() as Real;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<Real>() / n, pts.iter().map(|p| p.1).sum::<Real>() / n);
    let sxy: Real = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: Real = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// Three-point bending of a beam (span S = span_ratio·h, width b = width_ratio·h) on two
/// fixed rigid cylinders, loaded at mid-span by a rigid cylinder moving down at `speed`.
/// σ_f = 3 F_max S / (2 b h²); E from the slope k of the linear part, E = k S³ / (4 b h³)
/// (the tool displacement includes the contact compliance, so this E is a lower bound).
pub fn three_point_bending(bonds: BondParameters, s: &Specimen) -> Result<TestResult, EngineError> {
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
    let hist = load_until_failure(&mut w, -Vec3::Z, 0.2 * span)?;
    let peak = hist.iter().map(|p| p.1).fold(0.0, Real::max);
    let k = elastic_slope(&hist, peak);
    Ok(TestResult {
        strength: 3.0 * peak * span / (2.0 * b * h * h),
        modulus: k * span.powi(3) / (4.0 * b * h.powi(3)),
        peak_force: peak,
        elements: w.particles.len(),
        steps: w.steps,
    })
}

/// Uniaxial compression of a prism (length 2b along x, width b, thickness h) between rigid
/// platens, one fixed and one moving at `speed`. σ_c = F_max / (b h); E = k L / (b h).
pub fn uniaxial_compression(bonds: BondParameters, s: &Specimen) -> Result<TestResult, EngineError> {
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
    let hist = load_until_failure(&mut w, -Vec3::X, 0.1 * length)?;
    let peak = hist.iter().map(|p| p.1).fold(0.0, Real::max);
    let k = elastic_slope(&hist, peak);
    let area = b * h;
    Ok(TestResult {
        strength: peak / area,
        modulus: k * (x_hi - x_lo + 2.0 * s.radius) / area,
        peak_force: peak,
        elements: w.particles.len(),
        steps: w.steps,
    })
}

/// Mass-proportional damping c = 0.05 ω of the specimen's fundamental mode (a bar of length L:
/// ω ≈ π/L √(E/ρ)): it calms the ringing of a slow test while its drag stays below 1 % of the
/// failure load (the quasi-static check halves the speed and compares).
fn quasi_static_damping(w: &World, length: Real) -> Real {
    let e = w.bond_parameters.modulus;
    let rho = w.particles.masses.first().copied().unwrap_or(1.0) / w.particles.volumes.first().copied().unwrap_or(1.0);
    0.05 * std::f64::consts::PI / length * (e / rho).sqrt()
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
    pub bending: TestResult,
    pub compression: Option<TestResult>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub bonds: BondParameters,
    pub bending: TestResult,
    pub compression: Option<TestResult>,
    pub iterations: Vec<Iteration>,
    pub converged: bool,
}

/// Runs the virtual tests once with the given micro parameters.
pub fn evaluate(bonds: BondParameters, s: &Specimen, compression: bool) -> Result<Iteration, EngineError> {
    let bending = three_point_bending(bonds, s)?;
    let compression = if compression { Some(uniaxial_compression(bonds, s)?) } else { None };
    Ok(Iteration { bonds, bending, compression })
}

/// Iterates the bond strengths (and E_p when a modulus is asked for) until the virtual tests
/// hit the targets within `tolerance` (relative). The strengths of a quasi-static test scale
/// linearly with the bond strength, so each step is a secant update through the origin.
/// With both strengths given, σ_b^n follows σ_f and σ_b^s follows σ_c; with one of them,
/// σ_b^n = σ_b^s follow it together; E_p ← E_p E_target / E (bending slope).
pub fn calibrate(
    start: BondParameters,
    s: &Specimen,
    t: &Targets,
    tolerance: Real,
    max_iterations: u32,
) -> Result<Calibration, EngineError> {
    assert!(t.flexural.is_some() || t.compressive.is_some(), "a strength target is required");
    let mut bonds = start;
    let both = t.flexural.is_some() && t.compressive.is_some();
    if !both {
        bonds.shear_strength = bonds.normal_strength;
    }
    let mut iterations = Vec::new();
    loop {
        let it = evaluate(bonds, s, t.compressive.is_some())?;
        iterations.push(it);
        let miss = |got: Real, want: Real| (got / want - 1.0).abs();
        let flexural = t.flexural.map(|f| (it.bending.strength, f));
        let compressive = t.compressive.zip(it.compression).map(|(c, r)| (r.strength, c));
        let mut ok = [flexural, compressive].iter().flatten().all(|&(got, want)| miss(got, want) <= tolerance);
        if let Some(e) = t.modulus {
            ok &= miss(it.bending.modulus, e) <= tolerance;
        }
        if ok || iterations.len() as u32 >= max_iterations {
            return Ok(Calibration {
                bonds,
                bending: it.bending,
                compression: it.compression,
                iterations,
                converged: ok,
            });
        }
        if let Some(e) = t.modulus
            && it.bending.modulus > 0.0
        {
            bonds.modulus *= e / it.bending.modulus;
        }
        let ratio = |(got, want): (Real, Real)| want / got.max(1e-9);
        match (flexural, compressive) {
            (Some(f), Some(c)) => {
                bonds.normal_strength *= ratio(f);
                bonds.shear_strength *= ratio(c);
            }
            (Some(one), None) | (None, Some(one)) => {
                bonds.normal_strength *= ratio(one);
                bonds.shear_strength = bonds.normal_strength;
            }
            (None, None) => unreachable!("asserted above"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        Specimen { span_ratio: 6.0, width_ratio: 1.5, ..Specimen::new(0.008, 3) }
    }

    #[test]
    fn strengths_scale_linearly_with_bond_strength() {
        let s = small();
        let a = evaluate(bonds(40e3), &s, true).unwrap();
        let b = evaluate(bonds(80e3), &s, true).unwrap();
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
        let c =
            calibrate(bonds(60e3), &s, &Targets { flexural: Some(30e3), compressive: None, modulus: None }, 0.03, 6)
                .unwrap();
        assert!(c.converged, "{:?}", c.iterations.iter().map(|i| i.bending.strength).collect::<Vec<_>>());
        assert!((c.bending.strength / 30e3 - 1.0).abs() <= 0.03);
        assert!(c.iterations.len() <= 4);
    }

    #[test]
    fn calibration_hits_a_compressive_target_alone_with_equal_bond_strengths() {
        let s = small();
        let t = Targets { flexural: None, compressive: Some(40e3), modulus: None };
        let c = calibrate(bonds(60e3), &s, &t, 0.03, 6).unwrap();
        let sigma_c = c.compression.unwrap().strength;
        assert!(c.converged && (sigma_c / 40e3 - 1.0).abs() <= 0.03, "σ_c {sigma_c}");
        assert_eq!(c.bonds.normal_strength, c.bonds.shear_strength);
        assert!(c.iterations.len() <= 4);
    }
}

//! The bond parameters of a case: as the case gives them, or calibrated against the measured
//! strengths in `[ice.material.calibrate]` by the virtual tests of
//! [`icetank_core::calibration`] at the case's own resolution. A calibration takes minutes, so
//! its result is cached on disk, keyed by everything it depends on.

use crate::case::{Backend, Case};
use crate::error::IoError;
use icetank_core::bonds::BondParameters;
use icetank_core::calibration::{Report, Specimen, Targets, calibrate_reporting};
use icetank_core::stepper::{CpuStepper, Stepper};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Relative tolerance of a case's calibration (the 3 %).
pub const TOLERANCE: f64 = 0.03;
const MAX_ITERATIONS: u32 = 8;
/// Changes whenever the virtual tests change what they measure, so old cache entries are not used.
const METHOD: &str = "calibration-v7";
/// Changes whenever the plate-deflection test changes what it measures: only the calibrations
/// with a modulus target run it (v2: the load held until the deflection is steady).
const PLATE_METHOD: &str = "v2";

/// A calibration as stored in the cache and reported in the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRecord {
    /// Everything the result depends on, spelled out; the cache file must match it.
    pub key: String,
    pub radius_m: f64,
    pub layers: u32,
    pub element_modulus_pa: f64,
    pub bond_normal_strength_pa: f64,
    pub bond_shear_strength_pa: f64,
    /// What the virtual tests gave with the calibrated bonds, Pa.
    pub flexural_pa: f64,
    pub compressive_pa: Option<f64>,
    /// The modulus the virtual tests gave, Pa: the plate-deflection test's when it ran (a
    /// modulus target with the cantilever method), else the bending slope's (indicative: see
    /// docs/calibration.md).
    pub modulus_pa: f64,
    pub target_flexural_pa: Option<f64>,
    pub target_compressive_pa: Option<f64>,
    #[serde(default)]
    pub target_modulus_pa: Option<f64>,
    pub iterations: usize,
    /// Wall time the calibration took when it ran, s.
    pub wall_s: f64,
    /// The stepper the virtual tests ran on: the case's `run.backend` (the two backends
    /// differ at the rounding level, so each has its own calibrations).
    #[serde(default)]
    pub backend: Backend,
}

/// The bonds a case runs with, and where their strengths came from.
pub struct ResolvedBonds {
    pub bonds: BondParameters,
    /// Set when the strengths were calibrated; `from_cache` tells whether this build ran it.
    pub calibration: Option<(CalibrationRecord, PathBuf, bool)>,
}

/// Where calibrations are cached: `$ICETANK_CACHE_DIR`, else `$XDG_CACHE_HOME/icetank`, else
/// `~/.cache/icetank`, else `.icetank-cache` in the working directory.
pub fn cache_dir() -> PathBuf {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(d) = var("ICETANK_CACHE_DIR") {
        return d;
    }
    if let Some(d) = var("XDG_CACHE_HOME") {
        return d.join("icetank");
    }
    match var("HOME") {
        Some(h) => h.join(".cache").join("icetank"),
        None => PathBuf::from(".icetank-cache"),
    }
}

/// The bond parameters written in the case, with the strengths still to be calibrated (if any)
/// as their start values (62 kPa when none is given, paper Table 4).
fn given(case: &Case) -> BondParameters {
    let m = &case.ice.material;
    let normal = m.bond_normal_strength.or(m.bond_shear_strength).unwrap_or(62e3);
    BondParameters {
        modulus: m.elastic_modulus,
        poisson: m.poisson,
        normal_strength: normal,
        shear_strength: m.bond_shear_strength.unwrap_or(normal),
        friction: m.bond_friction,
        radius_multiplier: m.bond_radius_ratio,
        damping_ratio: m.bond_damping,
    }
}

fn specimen(case: &Case, radius: f64, layers: u32) -> Specimen {
    use crate::case::CalibrationMethod;
    use icetank_core::calibration::Method;
    let method = match case.ice.material.calibrate.map(|t| t.method).unwrap_or_default() {
        CalibrationMethod::ThreePoint => Method::ThreePoint,
        CalibrationMethod::Cantilever => Method::Cantilever,
    };
    // The in-situ tests float on the case's own water.
    Specimen {
        density: case.ice.density,
        water_density: case.tank.water_density,
        method,
        ..Specimen::new(radius, layers)
    }
}

fn targets(case: &Case) -> Option<Targets> {
    let t = case.ice.material.calibrate?;
    Some(Targets { flexural: t.flexural_strength, compressive: t.compressive_strength, modulus: t.elastic_modulus })
}

fn key(start: &BondParameters, s: &Specimen, t: &Targets, backend: Backend) -> String {
    // A modulus target and the gpu backend are appended only when given, so the entries of
    // strength-only calibrations on the CPU keep their keys.
    let modulus = t.modulus.map_or(String::new(), |e| format!(" modulus_target={e:?} plate={PLATE_METHOD}"));
    let backend = match backend {
        Backend::Cpu => "",
        Backend::Gpu => " backend=gpu",
    };
    format!(
        "{METHOD} method={} cantilever_ratio={:?} loading_time={:?} water_density={:?} \
         radius={:?} layers={} span_ratio={:?} width_ratio={:?} speed={:?} density={:?} \
         modulus={:?} poisson={:?} friction={:?} radius_multiplier={:?} damping={:?} \
         start_normal={:?} start_shear={:?} flexural={:?} compressive={:?} tolerance={TOLERANCE:?}{modulus}{backend}",
        s.method.as_str(),
        s.cantilever_ratio,
        s.loading_time,
        s.water_density,
        s.radius,
        s.layers,
        s.span_ratio,
        s.width_ratio,
        s.speed,
        s.density,
        start.modulus,
        start.poisson,
        start.friction,
        start.radius_multiplier,
        start.damping_ratio,
        start.normal_strength,
        start.shear_strength,
        t.flexural,
        t.compressive,
    )
}

/// FNV-1a: a stable 64-bit name for a cache key (std's hasher may change between releases; the
/// file holds the whole key, so a collision is detected, not trusted).
pub(crate) fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

fn cache_file(key: &str) -> PathBuf {
    cache_dir().join(format!("calibration-{:016x}.toml", fnv1a(key)))
}

fn read_cached(path: &Path, key: &str) -> Option<CalibrationRecord> {
    let text = std::fs::read_to_string(path).ok()?;
    let record: CalibrationRecord = toml::from_str(&text).ok()?;
    (record.key == key).then_some(record)
}

/// The cache file a build of this case would have to create by calibrating (None when the case
/// gives its bond strengths or the calibration is cached): lets a caller say it will take a while.
pub fn pending_calibration(case: &Case, radius: f64, layers: u32) -> Option<PathBuf> {
    let t = targets(case)?;
    let k = key(&given(case), &specimen(case, radius, layers), &t, case.run.backend);
    let path = cache_file(&k);
    read_cached(&path, &k).is_none().then_some(path)
}

/// The bond parameters of a case at element radius `radius` and `layers` layers: as given, or
/// calibrated (from the cache when it holds this calibration). A calibration that has to run
/// runs on the CPU; one on the gpu backend must be in the cache already
/// ([`resolve_bonds_reporting`] with the program's GPU stepper puts it there).
pub fn resolve_bonds(case: &Case, radius: f64, layers: u32) -> Result<ResolvedBonds, IoError> {
    if case.run.backend == Backend::Gpu && pending_calibration(case, radius, layers).is_some() {
        return Err(IoError::Other(
            "ice.material.calibrate: the calibration of this case on the gpu backend (run.backend) is not cached, \
             and building the case does not open a GPU: calibrate it first with the GPU's stepper (`icetank check` \
             and `icetank run` do so before they build)"
                .into(),
        ));
    }
    resolve_bonds_reporting(case, radius, layers, &mut CpuStepper, &mut |_| {})
}

/// [`resolve_bonds`], running a calibration that has to run on `stepper` (that of the case's
/// `run.backend`: the cache keeps the backends' calibrations apart) and telling `report` of
/// each virtual test and iteration.
pub fn resolve_bonds_reporting(
    case: &Case,
    radius: f64,
    layers: u32,
    stepper: &mut dyn Stepper,
    report: &mut dyn FnMut(Report),
) -> Result<ResolvedBonds, IoError> {
    let start = given(case);
    let Some(t) = targets(case) else {
        return Ok(ResolvedBonds { bonds: start, calibration: None });
    };
    let s = specimen(case, radius, layers);
    let k = key(&start, &s, &t, case.run.backend);
    let path = cache_file(&k);
    if let Some(r) = read_cached(&path, &k) {
        let bonds = BondParameters {
            normal_strength: r.bond_normal_strength_pa,
            shear_strength: r.bond_shear_strength_pa,
            modulus: r.element_modulus_pa,
            ..start
        };
        return Ok(ResolvedBonds { bonds, calibration: Some((r, path, true)) });
    }
    let started = std::time::Instant::now();
    let c = calibrate_reporting(start, &s, &t, TOLERANCE, MAX_ITERATIONS, stepper, report)
        .map_err(|e| IoError::Other(format!("the calibration of the ice material failed: {e}")))?;
    let record = CalibrationRecord {
        key: k,
        radius_m: radius,
        layers,
        element_modulus_pa: c.bonds.modulus,
        bond_normal_strength_pa: c.bonds.normal_strength,
        bond_shear_strength_pa: c.bonds.shear_strength,
        flexural_pa: c.bending.strength,
        compressive_pa: c.compression.map(|r| r.strength),
        modulus_pa: c.plate.map_or(c.bending.modulus, |p| p.modulus),
        target_flexural_pa: t.flexural,
        target_compressive_pa: t.compressive,
        target_modulus_pa: t.modulus,
        iterations: c.iterations.len(),
        wall_s: started.elapsed().as_secs_f64(),
        backend: case.run.backend,
    };
    if !c.converged {
        return Err(IoError::Other(format!(
            "ice.material.calibrate: the virtual tests did not reach the targets within {:.0} % in {} \
             iterations (σ_f = {:.0} Pa, σ_c = {:?} Pa with σ_b^n = {:.0} Pa, σ_b^s = {:.0} Pa); give the bond \
             strengths directly, or check that the targets suit this resolution ({layers} layers)",
            100.0 * TOLERANCE,
            record.iterations,
            record.flexural_pa,
            record.compressive_pa.map(|v| v.round()),
            record.bond_normal_strength_pa,
            record.bond_shear_strength_pa,
        )));
    }
    store(&path, &record)?;
    let bonds = BondParameters {
        normal_strength: c.bonds.normal_strength,
        shear_strength: c.bonds.shear_strength,
        modulus: c.bonds.modulus,
        ..start
    };
    Ok(ResolvedBonds { bonds, calibration: Some((record, path, false)) })
}

/// Writes a cache entry atomically (runs of a sweep may calibrate side by side).
fn store(path: &Path, record: &CalibrationRecord) -> Result<(), IoError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| IoError::file(dir, e))?;
    let text = toml::to_string(record).map_err(|e| IoError::Other(format!("cannot encode the calibration: {e}")))?;
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        IoError::file(&tmp, e)
    })?;
    std::fs::rename(&tmp, path).map_err(|e| IoError::file(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> (BondParameters, Specimen, Targets) {
        let bonds = BondParameters {
            modulus: 7.5e6,
            poisson: 0.3,
            normal_strength: 62e3,
            shear_strength: 62e3,
            friction: 0.2,
            radius_multiplier: 1.0,
            damping_ratio: 0.05,
        };
        let s = Specimen { density: 902.0, ..Specimen::new(0.005, 4) };
        (bonds, s, Targets { flexural: Some(33.4e3), compressive: None, modulus: None })
    }

    /// Every input of the calibration is part of its cache key; a cache file holding another
    /// key is not used, even under the same name.
    #[test]
    fn the_cache_key_covers_every_input_and_is_checked_on_read() {
        let (b, s, t) = inputs();
        let k = key(&b, &s, &t, Backend::Cpu);
        let changed = [
            key(&BondParameters { modulus: 7.6e6, ..b }, &s, &t, Backend::Cpu),
            key(&BondParameters { friction: 0.3, ..b }, &s, &t, Backend::Cpu),
            key(&BondParameters { damping_ratio: 0.1, ..b }, &s, &t, Backend::Cpu),
            key(&b, &Specimen { layers: 5, ..s }, &t, Backend::Cpu),
            key(&b, &Specimen { radius: 0.0051, ..s }, &t, Backend::Cpu),
            key(&b, &Specimen { density: 920.0, ..s }, &t, Backend::Cpu),
            key(&b, &s, &Targets { flexural: Some(33.5e3), ..t }, Backend::Cpu),
            key(&b, &s, &Targets { compressive: Some(55e3), ..t }, Backend::Cpu),
            key(&b, &s, &Targets { modulus: Some(60e6), ..t }, Backend::Cpu),
            key(&b, &s, &t, Backend::Gpu),
        ];
        for c in &changed {
            assert_ne!(c, &k);
            assert_ne!(fnv1a(c), fnv1a(&k));
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("entry.toml");
        let record = CalibrationRecord {
            key: k.clone(),
            radius_m: s.radius,
            layers: s.layers,
            element_modulus_pa: b.modulus,
            bond_normal_strength_pa: 14e3,
            bond_shear_strength_pa: 14e3,
            flexural_pa: 33.5e3,
            compressive_pa: None,
            modulus_pa: 4e6,
            target_flexural_pa: Some(33.4e3),
            target_compressive_pa: None,
            target_modulus_pa: None,
            iterations: 3,
            wall_s: 1.0,
            backend: Backend::Cpu,
        };
        store(&path, &record).unwrap();
        assert_eq!(read_cached(&path, &k), Some(record));
        assert_eq!(read_cached(&path, &changed[0]), None);
        std::fs::write(&path, "not toml [").unwrap();
        assert_eq!(read_cached(&path, &k), None, "a damaged entry is recalibrated, not trusted");
    }
}

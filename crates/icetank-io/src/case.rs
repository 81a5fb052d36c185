//! Case files: the TOML schema, inheritance (`extends`), presets, `--set` overrides and
//! validation. Every key is documented in docs/case-files.md; units are SI.

use crate::error::CaseError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The case-file format version this build reads.
pub const CASE_VERSION: u32 = 1;

/// Keys a preset may change: resolution, domain and duration, never material or speed.
pub const PRESET_KEYS: &[&str] = &[
    "ice.layers",
    "ice.radius",
    "ice.length",
    "ice.width",
    "ice.edge_x",
    "ice.clamp_width",
    "tank.length",
    "tank.width",
    "structure.start_x",
    "structure.cylinder.facets",
    "run.duration",
    "run.settle",
    "run.frame_interval",
    "run.snapshots",
    "run.window",
    "run.sample_rate",
];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Format version (1).
    pub version: u32,
    /// Case name, used for the default run directory `runs/<name>`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seed of every random choice (broken-ice fields).
    #[serde(default = "one")]
    pub seed: u64,
    /// Froude–Cauchy scale λ of the model, for full-scale figures (optional).
    #[serde(default)]
    pub scale: Option<f64>,
    #[serde(default)]
    pub tank: Tank,
    pub ice: Ice,
    pub structure: StructureSpec,
    #[serde(default)]
    pub water: WaterSpec,
    pub run: RunSpec,
    /// Named presets: tables of dotted keys (only [`PRESET_KEYS`]) applied by `--preset`.
    #[serde(default)]
    pub presets: BTreeMap<String, toml::Table>,
    /// Written by icetank into the case as run (derived values); ignored on input.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub derived: Option<toml::Table>,
}

fn one() -> u64 {
    1
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tank {
    /// Basin length along x, m (CSSRC: 8).
    pub length: f64,
    /// Basin width along y, m (CSSRC: 2); the basin spans y ∈ [−width/2, width/2].
    pub width: f64,
    /// Water depth, m (CSSRC: 1); the floor is at z = −depth.
    pub depth: f64,
    /// Water density ρ_w, kg/m³.
    pub water_density: f64,
    /// Ice–wall friction of the basin walls and floor.
    pub wall_friction: f64,
}

impl Default for Tank {
    fn default() -> Self {
        Tank { length: 8.0, width: 2.0, depth: 1.0, water_density: 1035.0, wall_friction: 0.1 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IceKind {
    Level,
    Broken,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ice {
    pub kind: IceKind,
    /// Ice thickness h, m.
    pub thickness: f64,
    /// Ice density ρ_ice, kg/m³.
    pub density: f64,
    /// Layers of elements through the thickness (or give `radius`).
    #[serde(default)]
    pub layers: Option<u32>,
    /// Element radius, m (or give `layers`).
    #[serde(default)]
    pub radius: Option<f64>,
    /// x of the near (free) ice edge, m.
    pub edge_x: f64,
    /// Sheet or field length along x from the edge, m.
    pub length: f64,
    /// Sheet or field width, m, centred on y = 0 (default: the tank width).
    #[serde(default)]
    pub width: Option<f64>,
    /// Width of the clamped bands along the sides and the far end of level ice, m.
    #[serde(default = "default_clamp")]
    pub clamp_width: f64,
    pub material: IceMaterial,
    /// Measured model-ice properties (reporting, Lindqvist, characteristic length).
    #[serde(default)]
    pub measured: Measured,
    /// Broken-ice field (kind = "broken").
    #[serde(default)]
    pub field: Option<FieldSpec>,
}

fn default_clamp() -> f64 {
    0.05
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IceMaterial {
    /// Element modulus E_p, Pa.
    pub elastic_modulus: f64,
    #[serde(default = "poisson")]
    pub poisson: f64,
    /// Bond tensile strength σ_b^n, Pa (with `calibrate`: the start of the iteration).
    #[serde(default)]
    pub bond_normal_strength: Option<f64>,
    /// Bond shear strength σ_b^s, Pa (with `calibrate`: the start of the iteration).
    #[serde(default)]
    pub bond_shear_strength: Option<f64>,
    /// Mohr–Coulomb friction of bonds μ_b.
    #[serde(default = "point_two")]
    pub bond_friction: f64,
    /// Ice–ice contact friction μ.
    #[serde(default = "point_two")]
    pub friction: f64,
    /// Coefficient of restitution of contacts, 0.15–1.
    #[serde(default = "restitution")]
    pub restitution: f64,
    /// Damping ratio of bond springs ζ_b.
    #[serde(default = "bond_damping")]
    pub bond_damping: f64,
    /// Bond disk radius over element radius λ̄.
    #[serde(default = "unit")]
    pub bond_radius_ratio: f64,
    /// Whether elements crush (physics.md "Crushing"): contacts carry at most σ_cr π r², bonds
    /// fail when pressed beyond σ_cr, elements crushed to half their radius leave the ice.
    /// Off: the paper's elastic elements.
    #[serde(default = "yes")]
    pub crushing: bool,
    /// Crushing strength σ_cr, Pa (default: `ice.measured.compressive_strength`; without
    /// either, the elements do not crush).
    #[serde(default)]
    pub crushing_strength: Option<f64>,

    /// Measured strengths to calibrate the bond strengths against (virtual tests at the case's
    /// resolution, run once and cached; see docs/calibration.md).
    #[serde(default)]
    pub calibrate: Option<CalibrationTargets>,
}

/// What the model ice measured, Pa: the bond strengths are iterated until the virtual
/// three-point bending and uniaxial compression tests reproduce them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationTargets {
    /// σ_f, Pa.
    pub flexural_strength: Option<f64>,
    /// σ_c, Pa.
    pub compressive_strength: Option<f64>,
    /// E, Pa, as the basin measured it (plate deflection): the element modulus E_p is then
    /// fitted too, to the plate-deflection test's E with the cantilever method (to the bending
    /// slope's with three-point). Δt ∝ 1/√E_p, so a stiffer E_p makes the run longer.
    #[serde(default)]
    pub elastic_modulus: Option<f64>,
    /// Which virtual test measures σ_f: "cantilever" (the basin's in-situ cantilever on the
    /// floating sheet, the default) or "three-point" (bending in air).
    #[serde(default)]
    pub method: CalibrationMethod,
}

/// The virtual flexural test of a calibration (docs/calibration.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CalibrationMethod {
    ThreePoint,
    #[default]
    Cantilever,
}

fn poisson() -> f64 {
    0.3
}
fn point_two() -> f64 {
    0.2
}
fn restitution() -> f64 {
    0.3
}
fn bond_damping() -> f64 {
    0.05
}
fn unit() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

impl Ice {
    /// Crushing strength of the elements, Pa, when they crush: `ice.material.crushing_strength`,
    /// else the measured compressive strength (`ice.measured`, else the calibration's target).
    pub fn crushing_strength(&self) -> Option<f64> {
        self.crushing_strength_from().map(|(s, _)| s)
    }

    /// The crushing strength with the key it comes from.
    pub fn crushing_strength_from(&self) -> Option<(f64, &'static str)> {
        let m = &self.material;
        if !m.crushing {
            return None;
        }
        let target = m.calibrate.and_then(|t| t.compressive_strength);
        m.crushing_strength
            .map(|s| (s, "ice.material.crushing_strength"))
            .or(self.measured.compressive_strength.map(|s| (s, "ice.measured.compressive_strength")))
            .or(target.map(|s| (s, "ice.material.calibrate.compressive_strength")))
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measured {
    /// Flexural strength σ_f, Pa.
    pub flexural_strength: Option<f64>,
    /// Compressive strength σ_c, Pa.
    pub compressive_strength: Option<f64>,
    /// Elastic modulus E of the ice, Pa (default for l_c and Lindqvist: the element modulus).
    pub modulus: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSpec {
    /// Smallest and largest floe side, m.
    pub floe_min: f64,
    pub floe_max: f64,
    /// Target area concentration, 0–1.
    pub concentration: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StructureKind {
    Cylinder,
    Plate,
    WassBow,
    Box,
    Mesh,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureSpec {
    pub kind: StructureKind,
    /// Tow (carriage) speed along +x, m/s.
    pub speed: f64,
    /// Ice–structure friction μ_w.
    pub friction: f64,
    /// x of the reference point when the tow starts, m.
    pub start_x: f64,
    /// y of the reference point, m.
    #[serde(default)]
    pub y: f64,
    /// Duration of the smooth speed ramp at the start of the tow, s.
    #[serde(default = "default_ramp")]
    pub ramp: f64,
    /// Record the normal force per mesh panel.
    #[serde(default)]
    pub panels: bool,
    #[serde(default)]
    pub cylinder: Option<CylinderSpec>,
    #[serde(default)]
    pub plate: Option<PlateSpec>,
    #[serde(default)]
    pub wass_bow: Option<WassBowSpec>,
    #[serde(default, rename = "box")]
    pub cuboid: Option<BoxSpec>,
    #[serde(default)]
    pub mesh: Option<MeshFileSpec>,
}

fn default_ramp() -> f64 {
    0.5
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderSpec {
    /// Diameter, m.
    pub diameter: f64,
    /// Height, m, from z = `bottom`.
    #[serde(default = "cyl_height")]
    pub height: f64,
    #[serde(default = "cyl_bottom")]
    pub bottom: f64,
    /// Number of side facets.
    #[serde(default = "facets")]
    pub facets: usize,
}
fn cyl_height() -> f64 {
    0.4
}
fn cyl_bottom() -> f64 {
    -0.2
}
fn facets() -> usize {
    64
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlateSpec {
    /// Width across the tank, m (not given in the paper: 0.40 by default in the cases).
    pub width: f64,
    /// Length along the slope, m.
    pub length: f64,
    pub thickness: f64,
    /// Angle between the plate and the undisturbed ice surface ahead, degrees (120° = a 60°
    /// slope whose lower edge leads).
    pub angle: f64,
    /// Length along the slope below the waterline, m.
    pub submerged: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WassBowSpec {
    pub length: f64,
    pub breadth_front: f64,
    pub breadth_back: f64,
    pub depth: f64,
    pub draft: f64,
    /// Degrees.
    pub stem_angle: f64,
    pub waterline_angle: f64,
    pub drift_angle: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    pub length: f64,
    pub width: f64,
    pub height: f64,
    /// z of the box centre relative to the waterline, m.
    #[serde(default)]
    pub centre_z: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshFileSpec {
    /// STL (binary or ASCII) or OBJ file, relative to the case file.
    pub file: String,
    /// Factor from file units to metres.
    #[serde(default = "unit")]
    pub scale: f64,
    /// Offset added after scaling: the file point that becomes the reference point is −offset, m.
    #[serde(default)]
    pub offset: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaterSpec {
    pub drag_vertical: f64,
    pub drag_horizontal: f64,
    pub drag_rotational: f64,
}

impl Default for WaterSpec {
    fn default() -> Self {
        WaterSpec { drag_vertical: 1.0, drag_horizontal: 0.5, drag_rotational: 0.1 }
    }
}

/// `run.dt`: "auto" or seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TimeStep {
    Seconds(f64),
    Word(String),
}

impl Default for TimeStep {
    fn default() -> Self {
        TimeStep::Word("auto".into())
    }
}

/// `run.window`: [t0, t1] in tow time, s, or a word: "contact" starts the window at the first
/// contact plus the time the structure needs to engage, as a case without a window does (so a
/// preset can undo the window of the case it extends).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Window {
    Given([f64; 2]),
    Word(String),
}

impl<'de> Deserialize<'de> for Window {
    // By hand for the message: an untagged enum says only that no variant matched.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Window;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("[t0, t1] in s of tow time, or \"contact\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Window, E> {
                Ok(Window::Word(v.to_string()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Window, A::Error> {
                let mut ends = Vec::new();
                while let Some(t) = seq.next_element::<f64>()? {
                    ends.push(t);
                }
                match ends[..] {
                    [a, b] => Ok(Window::Given([a, b])),
                    _ => Err(serde::de::Error::invalid_length(ends.len(), &self)),
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

impl RunSpec {
    /// The window the case fixes, if it fixes one.
    pub fn given_window(&self) -> Option<[f64; 2]> {
        match self.window {
            Some(Window::Given(w)) => Some(w),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Towing time after settling, s.
    pub duration: f64,
    /// Settling time with the structure parked, s.
    #[serde(default = "settle")]
    pub settle: f64,
    /// Time step: "auto" (α × the critical estimate) or seconds.
    #[serde(default)]
    pub dt: TimeStep,
    /// α of the automatic time step.
    #[serde(default = "dt_factor")]
    pub dt_factor: f64,
    /// Load samples per second (steps in a sample are averaged), Hz.
    #[serde(default = "sample_rate")]
    pub sample_rate: f64,
    /// Time between particle frames, s (0: none).
    #[serde(default = "frame_interval")]
    pub frame_interval: f64,
    /// Number of PNG snapshots over the tow.
    #[serde(default = "snapshots")]
    pub snapshots: u32,
    /// Statistics window: [t0, t1] in tow time, s, or "contact" (the default: from the first
    /// contact plus the time to engage the structure to the end, docs/analysis.md).
    #[serde(default)]
    pub window: Option<Window>,
    /// How load peaks are found: "drop" (failure events, the default) or "prominence".
    #[serde(default)]
    pub peaks: Option<String>,
    /// Checkpoint interval: simulated seconds (a number) or wall clock ("30s", "10min").
    #[serde(default)]
    pub checkpoint_every: Option<toml::Value>,
    /// Which stepper runs the case: "cpu" (the default) or "gpu" (docs/gpu.md).
    #[serde(default)]
    pub backend: Backend,
}

/// Where the step runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The CPU's threads (icetank_core::stepper::CpuStepper).
    #[default]
    Cpu,
    /// A GPU with 64-bit float shaders (icetank_gpu::GpuStepper).
    Gpu,
}

impl Backend {
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }
}

fn settle() -> f64 {
    0.5
}
fn dt_factor() -> f64 {
    0.2
}
fn sample_rate() -> f64 {
    1000.0
}
fn frame_interval() -> f64 {
    0.5
}
fn snapshots() -> u32 {
    4
}

/// A case as loaded: the merged table, where each key came from, and the typed case.
#[derive(Clone, Debug)]
pub struct LoadedCase {
    pub case: Case,
    /// The case file as given.
    pub path: PathBuf,
    /// The final table (after `extends`, preset and `--set`).
    pub table: toml::Table,
    pub preset: Option<String>,
    pub overrides: Vec<(String, String)>,
}

impl LoadedCase {
    /// Directory that relative paths in the case refer to.
    pub fn base_dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_default()
    }
}

/// Reads a case: parses it, merges the files it extends, applies a preset and `key=value`
/// overrides, then checks every value.
pub fn load_case(path: &Path, preset: Option<&str>, overrides: &[String]) -> Result<LoadedCase, CaseError> {
    let mut origins: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut table = read_with_extends(path, &mut origins, 0)?;
    let origin_of = |origins: &BTreeMap<String, PathBuf>, key: &str| -> PathBuf {
        let mut k = key.to_string();
        loop {
            if let Some(f) = origins.get(&k) {
                return f.clone();
            }
            match k.rfind('.') {
                Some(i) => k.truncate(i),
                None => return path.to_path_buf(),
            }
        }
    };
    if let Some(name) = preset {
        let presets = table.get("presets").and_then(|v| v.as_table()).cloned().unwrap_or_default();
        let Some(p) = presets.get(name).and_then(|v| v.as_table()) else {
            let known: Vec<&String> = presets.keys().collect();
            return Err(CaseError::new(
                path,
                "presets",
                format!("there is no preset `{name}`; this case defines {known:?}"),
            ));
        };
        for (key, value) in p {
            if !PRESET_KEYS.contains(&key.as_str()) {
                return Err(CaseError::new(
                    origin_of(&origins, &format!("presets.{name}")),
                    format!("presets.{name}.{key}"),
                    format!("a preset may change resolution, domain and duration only: one of {PRESET_KEYS:?}"),
                ));
            }
            set_path(&mut table, key, value.clone()).map_err(|m| CaseError::new(path, key.clone(), m))?;
        }
    }
    let mut pairs = Vec::new();
    for o in overrides {
        let Some((key, raw)) = o.split_once('=') else {
            return Err(CaseError::new(path, o.clone(), "an override is written key=value, e.g. ice.thickness=0.04"));
        };
        let (key, raw) = (key.trim(), raw.trim());
        let value = parse_value(raw);
        set_path(&mut table, key, value).map_err(|m| CaseError::new(path, key, m))?;
        origins.insert(key.to_string(), PathBuf::from("--set"));
        pairs.push((key.to_string(), raw.to_string()));
    }
    let case: Case = serde_path_to_error::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
        let key = e.path().to_string();
        let key = if key == "." { "-".to_string() } else { key };
        let message = e.into_inner().to_string();
        let message = message.split(" in `").next().unwrap_or(&message).to_string();
        CaseError::new(origin_of(&origins, &key), key, message)
    })?;
    validate(&case).map_err(|(key, message)| CaseError::new(origin_of(&origins, &key), key, message))?;
    Ok(LoadedCase { case, path: path.to_path_buf(), table, preset: preset.map(String::from), overrides: pairs })
}

/// A TOML literal, or the raw text as a string.
fn parse_value(raw: &str) -> toml::Value {
    match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.into()),
    }
}

fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("an empty part in the key path".into());
    }
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        let entry = t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| format!("`{p}` is not a table"))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn read_with_extends(
    path: &Path,
    origins: &mut BTreeMap<String, PathBuf>,
    depth: usize,
) -> Result<toml::Table, CaseError> {
    if depth > 8 {
        return Err(CaseError::new(path, "extends", "more than 8 levels of `extends` (a cycle?)"));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| CaseError::new(path, "-", format!("cannot read the case file: {e}")))?;
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let msg = e.to_string();
        CaseError::new(path, "-", format!("not valid TOML: {}", msg.trim()))
    })?;
    let base = match table.remove("extends") {
        None => None,
        Some(toml::Value::String(s)) => Some(s),
        Some(v) => return Err(CaseError::new(path, "extends", format!("expected a file name, found {v}"))),
    };
    let mut merged = match base {
        Some(b) => {
            let base_path = path.parent().unwrap_or(Path::new(".")).join(&b);
            if !base_path.exists() {
                return Err(CaseError::new(
                    path,
                    "extends",
                    format!("the base case `{}` does not exist", base_path.display()),
                ));
            }
            read_with_extends(&base_path, origins, depth + 1)?
        }
        None => toml::Table::new(),
    };
    record_origins(&table, "", path, origins);
    merge(&mut merged, table);
    Ok(merged)
}

fn record_origins(t: &toml::Table, prefix: &str, path: &Path, origins: &mut BTreeMap<String, PathBuf>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        origins.insert(key.clone(), path.to_path_buf());
        if let toml::Value::Table(sub) = v {
            record_origins(sub, &key, path, origins);
        }
    }
}

/// Deep merge: tables merge key by key, anything else in `top` replaces `base`.
fn merge(base: &mut toml::Table, top: toml::Table) {
    for (k, v) in top {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => merge(b, t),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn check(key: &str, value: f64, lo: f64, hi: f64, what: &str) -> Result<(), (String, String)> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err((key.to_string(), format!("{value} is out of range: {what} must be in [{lo}, {hi}]")))
    }
}

fn positive(key: &str, value: f64, what: &str) -> Result<(), (String, String)> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err((key.to_string(), format!("{value} is not valid: {what} must be a positive number")))
    }
}

/// Range checks of every value; returns the key path and what would be valid.
pub fn validate(c: &Case) -> Result<(), (String, String)> {
    if c.version != CASE_VERSION {
        let why = if c.version > CASE_VERSION {
            "it was written for a newer icetank"
        } else {
            "no icetank reads it (version 1 is the first)"
        };
        return Err((
            "version".into(),
            format!(
                "{} is not supported: {why}; icetank {} reads case-file version {CASE_VERSION}",
                c.version,
                env!("CARGO_PKG_VERSION")
            ),
        ));
    }
    if c.name.trim().is_empty() || c.name.contains(['/', '\\']) {
        return Err(("name".into(), "a case name is a non-empty word without slashes".into()));
    }
    let t = &c.tank;
    positive("tank.length", t.length, "the tank length (m)")?;
    positive("tank.width", t.width, "the tank width (m)")?;
    positive("tank.depth", t.depth, "the water depth (m)")?;
    check("tank.water_density", t.water_density, 900.0, 1300.0, "the water density (kg/m³)")?;
    check("tank.wall_friction", t.wall_friction, 0.0, 2.0, "the wall friction")?;
    let i = &c.ice;
    check("ice.thickness", i.thickness, 1e-3, 5.0, "the ice thickness (m)")?;
    check("ice.density", i.density, 100.0, t.water_density - 1.0, "the ice density (kg/m³, below the water's)")?;
    match (i.layers, i.radius) {
        (Some(_), Some(_)) => {
            return Err(("ice.layers".into(), "give either ice.layers or ice.radius, not both".into()));
        }
        (None, None) => return Err(("ice.layers".into(), "give ice.layers (1–20) or ice.radius (m)".into())),
        (Some(n), None) => check("ice.layers", n as f64, 1.0, 20.0, "the number of layers")?,
        (None, Some(r)) => check("ice.radius", r, 1e-4, i.thickness / 2.0, "the element radius (m, at most h/2)")?,
    }
    check("ice.edge_x", i.edge_x, 0.0, t.length, "the ice edge position (m, inside the tank)")?;
    check("ice.length", i.length, 0.01, t.length - i.edge_x, "the ice length (m, from the edge to the tank end)")?;
    if let Some(w) = i.width {
        check("ice.width", w, 0.01, t.width, "the ice width (m, at most the tank width)")?;
    }
    check("ice.clamp_width", i.clamp_width, 0.0, i.length / 2.0, "the clamped band (m)")?;
    let m = &i.material;
    check("ice.material.elastic_modulus", m.elastic_modulus, 1e3, 1e11, "the element modulus (Pa)")?;
    check("ice.material.poisson", m.poisson, 0.0, 0.49, "Poisson's ratio")?;
    for (key, v, what) in [
        ("ice.material.bond_normal_strength", m.bond_normal_strength, "the bond tensile strength (Pa)"),
        ("ice.material.bond_shear_strength", m.bond_shear_strength, "the bond shear strength (Pa)"),
    ] {
        match v {
            Some(v) => positive(key, v, what)?,
            None if m.calibrate.is_none() => {
                return Err((
                    key.into(),
                    format!(
                        "missing: give {what}, or the measured strengths to calibrate it from \
                         ([ice.material.calibrate] flexural_strength and/or compressive_strength, Pa)"
                    ),
                ));
            }
            None => {}
        }
    }
    if let Some(t) = &m.calibrate {
        if t.flexural_strength.is_none() && t.compressive_strength.is_none() {
            return Err((
                "ice.material.calibrate".into(),
                "give flexural_strength and/or compressive_strength (Pa) to calibrate against".into(),
            ));
        }
        for (key, v) in [
            ("ice.material.calibrate.flexural_strength", t.flexural_strength),
            ("ice.material.calibrate.compressive_strength", t.compressive_strength),
        ] {
            if let Some(v) = v {
                check(key, v, 100.0, 1e9, "a measured strength (Pa)")?;
            }
        }
        if let Some(e) = t.elastic_modulus {
            check("ice.material.calibrate.elastic_modulus", e, 1e4, 1e11, "a measured modulus (Pa)")?;
        }
    }
    check("ice.material.bond_friction", m.bond_friction, 0.0, 2.0, "the bond friction")?;
    check("ice.material.friction", m.friction, 0.0, 2.0, "the ice–ice friction")?;
    check(
        "ice.material.restitution",
        m.restitution,
        icetank_core::contact::MIN_RESTITUTION,
        1.0,
        "the restitution coefficient",
    )?;
    check("ice.material.bond_damping", m.bond_damping, 0.0, 0.2, "the bond damping ratio")?;
    check("ice.material.bond_radius_ratio", m.bond_radius_ratio, 0.1, 1.0, "λ̄")?;
    if let Some(v) = m.crushing_strength {
        if !m.crushing {
            return Err((
                "ice.material.crushing_strength".into(),
                "given with crushing = false: remove one of the two".into(),
            ));
        }
        check("ice.material.crushing_strength", v, 100.0, 1e9, "the crushing strength (Pa)")?;
    }
    for (k, v) in [
        ("ice.measured.flexural_strength", i.measured.flexural_strength),
        ("ice.measured.compressive_strength", i.measured.compressive_strength),
        ("ice.measured.modulus", i.measured.modulus),
    ] {
        if let Some(v) = v {
            positive(k, v, "a measured property (Pa)")?;
        }
    }
    match (i.kind, &i.field) {
        (IceKind::Broken, None) => {
            return Err((
                "ice.field".into(),
                "broken ice needs [ice.field] with floe_min, floe_max, concentration".into(),
            ));
        }
        (IceKind::Broken, Some(f)) => {
            check("ice.field.floe_min", f.floe_min, 2.0 * i.thickness, f.floe_max, "the smallest floe side (m)")?;
            check(
                "ice.field.floe_max",
                f.floe_max,
                f.floe_min,
                i.length.min(i.width.unwrap_or(t.width)),
                "the largest floe side (m)",
            )?;
            check("ice.field.concentration", f.concentration, 0.05, 0.8, "the concentration (fraction)")?;
        }
        (IceKind::Level, Some(_)) => {
            return Err((
                "ice.field".into(),
                "[ice.field] is for kind = \"broken\"; remove it or change ice.kind".into(),
            ));
        }
        _ => {}
    }
    let s = &c.structure;
    check("structure.speed", s.speed, 0.0, 5.0, "the tow speed (m/s)")?;
    check("structure.friction", s.friction, 0.0, 2.0, "the ice–structure friction")?;
    check("structure.start_x", s.start_x, 0.0, t.length, "the start position (m, inside the tank)")?;
    check("structure.y", s.y, -t.width / 2.0, t.width / 2.0, "the lateral position (m)")?;
    check("structure.ramp", s.ramp, 0.0, 100.0, "the ramp time (s)")?;
    let need = |present: bool, table: &str| -> Result<(), (String, String)> {
        if present {
            Ok(())
        } else {
            Err((format!("structure.{table}"), format!("kind = \"{table}\" needs a [structure.{table}] table")))
        }
    };
    match s.kind {
        StructureKind::Cylinder => {
            need(s.cylinder.is_some(), "cylinder")?;
            let g = s.cylinder.as_ref().unwrap();
            check("structure.cylinder.diameter", g.diameter, 1e-3, t.width, "the diameter (m)")?;
            positive("structure.cylinder.height", g.height, "the height (m)")?;
            check("structure.cylinder.facets", g.facets as f64, 8.0, 4096.0, "the facet count")?;
        }
        StructureKind::Plate => {
            need(s.plate.is_some(), "plate")?;
            let g = s.plate.as_ref().unwrap();
            check("structure.plate.width", g.width, 1e-3, t.width, "the plate width (m)")?;
            positive("structure.plate.length", g.length, "the plate length (m)")?;
            positive("structure.plate.thickness", g.thickness, "the plate thickness (m)")?;
            check("structure.plate.angle", g.angle, 91.0, 179.0, "the plate angle (degrees)")?;
            check("structure.plate.submerged", g.submerged, 0.0, g.length, "the submerged length (m)")?;
        }
        StructureKind::WassBow => {
            need(s.wass_bow.is_some(), "wass_bow")?;
            let g = s.wass_bow.as_ref().unwrap();
            positive("structure.wass_bow.length", g.length, "the length (m)")?;
            positive("structure.wass_bow.breadth_front", g.breadth_front, "the front breadth (m)")?;
            positive("structure.wass_bow.breadth_back", g.breadth_back, "the back breadth (m)")?;
            check("structure.wass_bow.draft", g.draft, 1e-3, g.depth, "the draft (m, below the depth)")?;
            check("structure.wass_bow.stem_angle", g.stem_angle, 5.0, 90.0, "the stem angle (degrees)")?;
            check("structure.wass_bow.waterline_angle", g.waterline_angle, 5.0, 90.0, "the waterline angle (degrees)")?;
            check("structure.wass_bow.drift_angle", g.drift_angle, 5.0, 90.0, "the drift angle (degrees)")?;
        }
        StructureKind::Box => {
            need(s.cuboid.is_some(), "box")?;
            let g = s.cuboid.as_ref().unwrap();
            positive("structure.box.length", g.length, "the length (m)")?;
            positive("structure.box.width", g.width, "the width (m)")?;
            positive("structure.box.height", g.height, "the height (m)")?;
        }
        StructureKind::Mesh => {
            need(s.mesh.is_some(), "mesh")?;
            positive("structure.mesh.scale", s.mesh.as_ref().unwrap().scale, "the scale")?;
        }
    }
    let w = &c.water;
    check("water.drag_vertical", w.drag_vertical, 0.0, 10.0, "C_dv")?;
    check("water.drag_horizontal", w.drag_horizontal, 0.0, 10.0, "C_dh")?;
    check("water.drag_rotational", w.drag_rotational, 0.0, 10.0, "C_r")?;
    let r = &c.run;
    check("run.duration", r.duration, 0.0, 1e5, "the towing time (s)")?;
    check("run.settle", r.settle, 0.0, 1e4, "the settling time (s)")?;
    match &r.dt {
        TimeStep::Seconds(v) => positive("run.dt", *v, "the time step (s)")?,
        TimeStep::Word(w) if w == "auto" => {}
        TimeStep::Word(w) => {
            return Err(("run.dt".into(), format!("`{w}` is not valid: run.dt is \"auto\" or a number of seconds")));
        }
    }
    check("run.dt_factor", r.dt_factor, 0.01, 1.0, "α of the automatic time step")?;
    check("run.sample_rate", r.sample_rate, 1.0, 1e6, "the load sample rate (Hz)")?;
    check("run.frame_interval", r.frame_interval, 0.0, 1e5, "the frame interval (s, 0 = none)")?;
    check("run.snapshots", r.snapshots as f64, 0.0, 100.0, "the number of snapshots")?;
    if let Some(Window::Word(w)) = &r.window
        && w != "contact"
    {
        return Err((
            "run.window".into(),
            format!("`{w}` is not valid: run.window is [t0, t1] (s of tow time) or \"contact\""),
        ));
    }
    if let Some([a, b]) = r.given_window()
        && !(a.is_finite() && b.is_finite() && a < b)
    {
        return Err((
            "run.window".into(),
            format!("[{a}, {b}] is not valid: give [t0, t1] with t0 < t1 (s of tow time)"),
        ));
    }
    // A window past the end of the tow would only be found when the run is over.
    if let Some([a, b]) = r.given_window()
        && b > r.duration * (1.0 + 1e-9)
    {
        return Err((
            "run.window".into(),
            format!(
                "[{a}, {b}] ends after the tow (run.duration = {} s): give t1 ≤ {}, or a longer run.duration",
                r.duration, r.duration
            ),
        ));
    }
    if let Some(p) = &r.peaks
        && icetank_core::analysis::stats::PeakRule::by_name(p).is_none()
    {
        return Err(("run.peaks".into(), format!("\"{p}\" is not a peak rule: give \"drop\" or \"prominence\"")));
    }
    if let Some(v) = &r.checkpoint_every {
        crate::checkpoint::Interval::parse(v).map_err(|m| ("run.checkpoint_every".to_string(), m))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(path: &str, sets: &[&str]) -> Case {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path);
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        load_case(&root, None, &sets).unwrap().case
    }

    #[test]
    fn crushing_takes_the_measured_compressive_strength_else_the_calibration_target() {
        let measured = case("cases/cssrc/101.toml", &["ice.material.crushing=true"]);
        assert_eq!(measured.ice.crushing_strength_from(), Some((51.6e3, "ice.measured.compressive_strength")));
        let target = case(
            "cases/examples/plate-calibrated.toml",
            &["ice.material.crushing=true", "ice.material.calibrate.compressive_strength=55.3e3"],
        );
        assert_eq!(target.ice.crushing_strength_from(), Some((55.3e3, "ice.material.calibrate.compressive_strength")));
        let off = case(
            "cases/examples/plate-calibrated.toml",
            &["ice.material.crushing=false", "ice.material.calibrate.compressive_strength=55.3e3"],
        );
        assert_eq!(off.ice.crushing_strength(), None, "crushing = false keeps the elements elastic");
    }

    #[test]
    fn a_window_of_contact_undoes_the_window_a_case_extends() {
        // The Wass bow's base case fixes the paper's [5, 35] s.
        assert_eq!(case("cases/wass/level-h030.toml", &[]).run.given_window(), Some([5.0, 35.0]));
        let contact = case("cases/wass/level-h030.toml", &["run.window=\"contact\""]);
        assert_eq!(contact.run.window, Some(Window::Word("contact".into())));
        assert_eq!(contact.run.given_window(), None);
        // Integers read as seconds; the case as run writes the word back as it came.
        assert_eq!(case("cases/wass/level-h030.toml", &["run.window=[5,30]"]).run.given_window(), Some([5.0, 30.0]));
        let text = toml::to_string(&contact.run).unwrap();
        assert!(text.contains("window = \"contact\""), "{text}");
        assert_eq!(toml::from_str::<RunSpec>(&text).unwrap(), contact.run);
    }
}

//! Statistics of a load history as written in loads.csv, and the Lindqvist check, in the
//! shape summary.json and `icetank stats --json` share.

use crate::case::{Case, StructureKind};
use crate::error::IoError;
use icetank_core::analysis::lindqvist::{LindqvistInput, LindqvistResult, lindqvist};
use icetank_core::analysis::stats::{PeakRule, Statistics, statistics, window};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A load history: tow time (s) and the six components (N, N·m).
#[derive(Clone, Debug, Default)]
pub struct LoadHistory {
    pub times: Vec<f64>,
    /// fx, fy, fz, mx, my, mz.
    pub components: [Vec<f64>; 6],
    pub contacts: Vec<f64>,
    pub broken: Vec<f64>,
}

pub const COMPONENTS: [&str; 6] = ["fx", "fy", "fz", "mx", "my", "mz"];

/// Reads loads.csv (the columns named in its header, at least time_s and fx_n).
pub fn read_loads(path: &Path) -> Result<LoadHistory, IoError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| IoError::Other(format!("{}: {e}", path.display())))?;
    let headers = r.headers().map_err(|e| IoError::Other(format!("{}: {e}", path.display())))?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let t_col = col("time_s").ok_or_else(|| IoError::Other(format!("{}: no time_s column", path.display())))?;
    let names = ["fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm"];
    let cols: Vec<Option<usize>> = names.iter().map(|n| col(n)).collect();
    if cols[0].is_none() {
        return Err(IoError::Other(format!(
            "{}: no fx_n column (expected header {})",
            path.display(),
            crate::recorders::LOADS_HEADER
        )));
    }
    let (c_col, b_col) = (col("contacts"), col("broken_bonds"));
    let mut h = LoadHistory::default();
    for (row, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| IoError::Other(format!("{}: row {}: {e}", path.display(), row + 2)))?;
        let get = |c: Option<usize>| -> Result<f64, IoError> {
            match c {
                None => Ok(0.0),
                Some(c) => rec.get(c).unwrap_or("").trim().parse::<f64>().map_err(|_| {
                    IoError::Other(format!(
                        "{}: row {}: `{}` is not a number",
                        path.display(),
                        row + 2,
                        rec.get(c).unwrap_or("")
                    ))
                }),
            }
        };
        h.times.push(get(Some(t_col))?);
        for (k, c) in cols.iter().enumerate() {
            h.components[k].push(get(*c)?);
        }
        h.contacts.push(get(c_col)?);
        h.broken.push(get(b_col)?);
    }
    Ok(h)
}

/// energy.csv as columns: its header names and one vector per column.
#[derive(Clone, Debug, Default)]
pub struct EnergyHistory {
    pub names: Vec<String>,
    pub columns: Vec<Vec<f64>>,
}

impl EnergyHistory {
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names.iter().position(|n| n == name).map(|k| &self.columns[k][..])
    }
}

/// Reads energy.csv.
pub fn read_energy(path: &Path) -> Result<EnergyHistory, IoError> {
    let table = read_table(path)?;
    let mut columns = Vec::new();
    for (name, c) in table.names.iter().zip(table.columns) {
        match c {
            Column::Numbers(v) => columns.push(v),
            Column::Integers(v) => columns.push(v.into_iter().map(|i| i as f64).collect()),
            Column::Text(_) => {
                return Err(IoError::Other(format!("{}: column {name} is not a number", path.display())));
            }
        }
    }
    Ok(EnergyHistory { names: table.names, columns })
}

/// One column of a CSV output, typed by what every row holds.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// Whole numbers in every row (element ids, counts).
    Integers(Vec<i64>),
    /// Numbers; an empty field (a value that does not apply) is NaN.
    Numbers(Vec<f64>),
    /// Anything else (a bond's failure mode).
    Text(Vec<String>),
}

/// A CSV output as columns, in the order of its header.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub names: Vec<String>,
    pub columns: Vec<Column>,
}

/// Reads any CSV file icetank writes (loads.csv, energy.csv, bond_breaks.csv, sweep.csv, …)
/// into typed columns: what the Python package hands out as arrays.
pub fn read_table(path: &Path) -> Result<Table, IoError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| IoError::Other(format!("{}: {e}", path.display())))?;
    let names: Vec<String> =
        r.headers().map_err(|e| IoError::Other(format!("{}: {e}", path.display())))?.iter().map(String::from).collect();
    let mut fields: Vec<Vec<String>> = vec![Vec::new(); names.len()];
    for (row, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| IoError::Other(format!("{}: row {}: {e}", path.display(), row + 2)))?;
        for (k, column) in fields.iter_mut().enumerate() {
            column.push(rec.get(k).unwrap_or("").trim().to_string());
        }
    }
    let columns = fields
        .into_iter()
        .map(|f| {
            if let Ok(v) = f.iter().map(|x| x.parse::<i64>()).collect::<Result<Vec<_>, _>>()
                && !v.is_empty()
            {
                return Column::Integers(v);
            }
            let number = |x: &String| if x.is_empty() { Ok(f64::NAN) } else { x.parse::<f64>() };
            match f.iter().map(number).collect::<Result<Vec<_>, _>>() {
                Ok(v) => Column::Numbers(v),
                Err(_) => Column::Text(f),
            }
        })
        .collect();
    Ok(Table { names, columns })
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ComponentStats {
    pub mean: f64,
    /// 95 % interval of the mean from the history's autocorrelation (batch means).
    pub mean_ci95: Option<[f64; 2]>,
    pub std: f64,
    pub max: f64,
    pub min: f64,
    /// The mean of the peaks (one per failure event); null when the peak rule finds none.
    pub mean_peak: Option<f64>,
    pub n_peaks: usize,
    /// 95 % interval of the mean peak across events.
    pub mean_peak_ci95: Option<[f64; 2]>,
    /// Mean time between failure events, s.
    pub mean_failure_period_s: Option<f64>,
    pub dominant_frequency_hz: f64,
}

impl From<Statistics> for ComponentStats {
    fn from(s: Statistics) -> Self {
        ComponentStats {
            mean: s.mean,
            mean_ci95: s.mean_ci95,
            std: s.std,
            max: s.max,
            min: s.min,
            mean_peak: s.mean_peak,
            n_peaks: s.n_peaks,
            mean_peak_ci95: s.mean_peak_ci95,
            mean_failure_period_s: s.mean_failure_period,
            dominant_frequency_hz: s.dominant_frequency,
        }
    }
}

/// Ice resistance: the positive magnitude −F_x of the load on a structure towed in +x.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IceLoad {
    /// Peaks of the ice load under the statistics' peak rule.
    pub n_peaks: usize,
    pub mean_peak_ci95: Option<[f64; 2]>,
    pub mean_failure_period_s: Option<f64>,
    pub mean: f64,
    /// 95 % interval of the mean from the history's autocorrelation (batch means).
    pub mean_ci95: Option<[f64; 2]>,
    pub max: f64,
    /// The mean of the failure peaks; null when the peak rule finds none.
    pub mean_peak: Option<f64>,
    pub std: f64,
    pub note: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct StatsReport {
    pub window_s: [f64; 2],
    pub samples: usize,
    pub load: BTreeMap<String, ComponentStats>,
    pub ice_load_n: IceLoad,
    pub peak_rule: PeakRule,
}

/// Tow time of the first sample in contact: the first with a contact in the `contacts`
/// column, or, for a history without contact counts (basin data), the first nonzero load.
pub fn first_contact(h: &LoadHistory) -> Option<f64> {
    let counted = h.contacts.iter().any(|&c| c > 0.0);
    (0..h.times.len())
        .find(|&k| if counted { h.contacts[k] > 0.0 } else { (0..3).any(|c| h.components[c][k] != 0.0) })
        .map(|k| h.times[k])
}

/// The statistics window and how it was chosen.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WindowChoice {
    pub window_s: [f64; 2],
    pub rule: String,
    /// First contact seen in the history, s.
    pub first_contact_s: Option<f64>,
}

/// The default window (SPEC §2.10): from the first contact in the history plus `engage`
/// seconds (the time the structure needs to bring its widest section at the ice's depth to
/// the ice edge) to the end; `given` wins when there is one.
pub fn choose_window(h: &LoadHistory, engage: f64, given: Option<[f64; 2]>) -> WindowChoice {
    let first_contact_s = first_contact(h);
    let end = h.times.last().copied().unwrap_or(0.0);
    if let Some(w) = given {
        return WindowChoice { window_s: w, rule: "given (run.window or --window)".into(), first_contact_s };
    }
    // A window needs a few samples: a contact in the last ones leaves none.
    let samples = |t0: f64| window(&h.times, t0, end).len();
    match first_contact_s {
        None => WindowChoice {
            window_s: [0.5 * end, end],
            rule: "no contact in the history: the second half of it".into(),
            first_contact_s,
        },
        Some(t) if samples(t) < 16 => WindowChoice {
            window_s: [0.5 * end, end],
            rule: format!("the first contact at {t:.3} s leaves too few samples: the second half of the history"),
            first_contact_s,
        },
        Some(t) if t + engage < end => WindowChoice {
            window_s: [t + engage, end],
            rule: format!(
                "from contact: the first contact at {t:.3} s plus {engage:.3} s for the widest section at the ice's \
                 depth to reach the ice edge, to the end"
            ),
            first_contact_s,
        },
        Some(t) => WindowChoice {
            window_s: [t.min(end - 1e-9), end],
            rule: format!(
                "from the first contact at {t:.3} s: the structure is not fully engaged ({engage:.3} s more) before \
                 the end"
            ),
            first_contact_s,
        },
    }
}

/// A warning when the window holds samples from before the first contact in the history,
/// when the structure had not met the ice yet (a given window can start there; SPEC §2.10's
/// never does): their zero load pulls the mean down.
pub fn window_before_contact(h: &LoadHistory, w: [f64; 2]) -> Option<String> {
    let t = first_contact(h)?;
    let before = window(&h.times, w[0], w[1]).filter(|&k| h.times[k] < t).count();
    (before > 0).then(|| {
        format!(
            "the statistics window starts at {:.3} s, {:.3} s before the first contact at {t:.3} s: {before} of its \
             samples come from before the structure met the ice; start run.window (or --window) at the first \
             contact or later, or set run.window = \"contact\" to start it at the first contact plus the time to engage",
            w[0],
            t - w[0]
        )
    })
}

/// Statistics of every component over [t0, t1] (tow time).
pub fn stats_report(h: &LoadHistory, w: [f64; 2], rule: &PeakRule) -> Result<StatsReport, IoError> {
    let r = window(&h.times, w[0], w[1]);
    if r.len() < 2 {
        return Err(IoError::Other(format!(
            "the window [{}, {}] s holds {} samples; the history covers [{}, {}] s",
            w[0],
            w[1],
            r.len(),
            h.times.first().copied().unwrap_or(0.0),
            h.times.last().copied().unwrap_or(0.0)
        )));
    }
    let t = &h.times[r.clone()];
    let mut load = BTreeMap::new();
    for (k, name) in COMPONENTS.iter().enumerate() {
        load.insert(name.to_string(), statistics(t, &h.components[k][r.clone()], rule).into());
    }
    let resistance: Vec<f64> = h.components[0][r.clone()].iter().map(|f| -f).collect();
    let s = statistics(t, &resistance, rule);
    Ok(StatsReport {
        window_s: w,
        samples: r.len(),
        load,
        ice_load_n: IceLoad {
            n_peaks: s.n_peaks,
            mean_peak_ci95: s.mean_peak_ci95,
            mean_failure_period_s: s.mean_failure_period,
            mean: s.mean,
            mean_ci95: s.mean_ci95,
            max: s.max,
            mean_peak: s.mean_peak,
            std: s.std,
            note: "ice resistance: the positive magnitude -F_x (N) of the load on a structure towed in +x".into(),
        },
        peak_rule: *rule,
    })
}

/// Lindqvist's resistance for a ship case, with the inputs it used.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LindqvistReport {
    pub inputs: LindqvistInput,
    #[serde(flatten)]
    pub result: LindqvistResult,
    /// Where E came from.
    pub modulus_source: String,
}

/// Lindqvist inputs of a case: ships only (the Wass bow), and only with a measured flexural
/// strength. E is the measured modulus when given, else the element modulus (stated).
pub fn lindqvist_for_case(c: &Case) -> Result<LindqvistReport, String> {
    let s = &c.structure;
    let bow = match (s.kind, &s.wass_bow) {
        (StructureKind::WassBow, Some(b)) => b,
        _ => return Err("Lindqvist's formula is for ship bows (structure.kind = \"wass_bow\")".into()),
    };
    let sigma_f =
        c.ice.measured.flexural_strength.ok_or(
            "Lindqvist needs ice.measured.flexural_strength (Pa), the flexural strength of the ice".to_string(),
        )?;
    let calibrated = c.ice.material.calibrate.and_then(|t| t.elastic_modulus);
    let (modulus, source) = match (c.ice.measured.modulus, calibrated) {
        (Some(e), _) => (e, "ice.measured.modulus".to_string()),
        (None, Some(e)) => (e, "ice.material.calibrate.elastic_modulus".to_string()),
        (None, None) => {
            (c.ice.material.elastic_modulus, "ice.material.elastic_modulus (no ice.measured.modulus given)".to_string())
        }
    };
    let inputs = LindqvistInput {
        thickness: c.ice.thickness,
        flexural_strength: sigma_f,
        modulus,
        poisson: c.ice.material.poisson,
        breadth: bow.breadth_front,
        stem_angle_deg: bow.stem_angle,
        waterline_angle_deg: bow.waterline_angle,
        friction: s.friction,
        speed: s.speed,
        water_density: c.tank.water_density,
    };
    Ok(LindqvistReport { inputs, result: lindqvist(&inputs), modulus_source: source })
}

/// One case input at model and full scale.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScaledInput {
    pub name: String,
    pub model: f64,
    pub full: f64,
    pub unit: String,
}

/// The case's inputs at full scale (Froude–Cauchy at the case's λ; None without `scale`):
/// what the model test stands for.
pub fn full_scale_inputs(c: &crate::case::Case) -> Option<Vec<ScaledInput>> {
    use icetank_core::analysis::scaling::{Quantity, to_full};
    let lambda = c.scale?;
    let mut rows = Vec::new();
    let mut push = |name: &str, model: f64, q: Quantity, unit: &str| {
        rows.push(ScaledInput { name: name.into(), model, full: to_full(model, q, lambda), unit: unit.into() })
    };
    push("ice thickness", c.ice.thickness, Quantity::Length, "m");
    push("tow speed", c.structure.speed, Quantity::Velocity, "m/s");
    let m = &c.ice.measured;
    let targets = c.ice.material.calibrate;
    if let Some(f) = m.flexural_strength.or(targets.and_then(|t| t.flexural_strength)) {
        push("flexural strength", f, Quantity::Stress, "Pa");
    }
    if let Some(s) = m.compressive_strength.or(targets.and_then(|t| t.compressive_strength)) {
        push("compressive strength", s, Quantity::Stress, "Pa");
    }
    match m.modulus.or(targets.and_then(|t| t.elastic_modulus)) {
        Some(e) => push("ice modulus (measured)", e, Quantity::Stress, "Pa"),
        None => push("element modulus E_p", c.ice.material.elastic_modulus, Quantity::Stress, "Pa"),
    }
    let s = &c.structure;
    if let Some(cy) = &s.cylinder {
        push("cylinder diameter", cy.diameter, Quantity::Length, "m");
    }
    if let Some(p) = &s.plate {
        push("plate width", p.width, Quantity::Length, "m");
    }
    if let Some(w) = &s.wass_bow {
        push("bow length", w.length, Quantity::Length, "m");
        push("breadth (back)", w.breadth_back, Quantity::Length, "m");
        push("draft", w.draft, Quantity::Length, "m");
    }
    push("tow duration", c.run.duration, Quantity::Time, "s");
    Some(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_csv_reads_back_as_typed_columns_in_header_order() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bond_breaks.csv");
        std::fs::write(&p, "time_s,element_a,mode,lindqvist_n\n0.5,12,tension,\n1.25,7,shear,3.5\n").unwrap();
        let t = read_table(&p).unwrap();
        assert_eq!(t.names, ["time_s", "element_a", "mode", "lindqvist_n"]);
        assert_eq!(t.columns[0], Column::Numbers(vec![0.5, 1.25]));
        assert_eq!(t.columns[1], Column::Integers(vec![12, 7]));
        assert_eq!(t.columns[2], Column::Text(vec!["tension".into(), "shear".into()]));
        let Column::Numbers(l) = &t.columns[3] else { panic!("{:?}", t.columns[3]) };
        assert!(l[0].is_nan() && l[1] == 3.5, "an empty field is NaN: {l:?}");
        assert!(read_energy(&p).is_err(), "a text column is not an energy");
    }

    /// A history that is flat zero until contact at 1.05 s, then loaded.
    fn flat_then_loaded(with_contacts: bool) -> LoadHistory {
        let mut h = LoadHistory::default();
        for k in 0..4000 {
            let t = (k + 1) as f64 * 1e-3;
            let loaded = t >= 1.05;
            h.times.push(t);
            let f = if loaded { -(50.0 + 30.0 * (20.0 * t).sin()) } else { 0.0 };
            for (c, column) in h.components.iter_mut().enumerate() {
                column.push(if c == 0 { f } else { 0.0 });
            }
            h.contacts.push(if with_contacts && loaded { 3.0 } else { 0.0 });
            h.broken.push(0.0);
        }
        h
    }

    #[test]
    fn a_flat_zero_start_puts_the_window_at_the_first_contact() {
        for with_contacts in [true, false] {
            let h = flat_then_loaded(with_contacts);
            let c = choose_window(&h, 0.0, None);
            assert!((c.first_contact_s.unwrap() - 1.05).abs() < 1e-9, "{:?}", c.first_contact_s);
            assert!((c.window_s[0] - 1.05).abs() < 1e-9 && c.window_s[1] == 4.0, "{:?}", c.window_s);
            // With the time to engage the structure's widest section.
            let c = choose_window(&h, 0.6, None);
            assert!((c.window_s[0] - 1.65).abs() < 1e-9);
            let r = stats_report(&h, c.window_s, &PeakRule::default()).unwrap();
            assert!(r.ice_load_n.mean > 40.0, "no zero load in the window: {}", r.ice_load_n.mean);
        }
        // A given window wins; a history without contact, or with a contact only in its last
        // samples, falls back to its second half.
        let h = flat_then_loaded(true);
        let mut late = h.clone();
        late.contacts.iter_mut().enumerate().for_each(|(k, c)| *c = if k >= 3995 { 1.0 } else { 0.0 });
        let c = choose_window(&late, 0.0, None);
        assert_eq!(c.window_s, [2.0, 4.0], "{}", c.rule);
        let given = choose_window(&h, 0.6, Some([0.2, 3.0]));
        assert_eq!(given.window_s, [0.2, 3.0]);
        // It holds the samples from 0.2 s to the contact at 1.05 s (sampled every ms): 850.
        let warning = window_before_contact(&h, given.window_s).expect("a window from before the first contact");
        assert!(warning.contains("850 of its samples") && warning.contains("0.850 s before"), "{warning}");
        for start in [1.05, 1.5] {
            assert_eq!(window_before_contact(&h, [start, 3.0]), None);
        }
        assert_eq!(window_before_contact(&h, choose_window(&h, 0.6, None).window_s), None);
        let mut idle = h.clone();
        idle.contacts.iter_mut().for_each(|c| *c = 0.0);
        idle.components[0].iter_mut().for_each(|f| *f = 0.0);
        assert_eq!(choose_window(&idle, 0.6, None).window_s, [2.0, 4.0]);
    }
}

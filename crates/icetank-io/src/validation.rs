//! Validation against a basin (docs/validation.md): a suite of cases, the references its runs
//! are compared with (a measured file the user brings, or Lindqvist's formula), and the
//! comparison. Reading and comparing only; `icetank validate` runs the cases.

use crate::error::CaseError;
use crate::report::COMPONENTS;
use crate::runner::Summary;
use icetank_core::analysis::stats::student_t_975;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which statistic of a load history over the run's window is compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    Mean,
    /// The mean of the failure peaks (the statistics' peak rule).
    MeanPeak,
    Max,
    /// Standard deviation.
    Std,
}

impl Statistic {
    pub const NAMES: [&'static str; 4] = ["mean", "mean_peak", "max", "std"];

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "mean" => Some(Statistic::Mean),
            "mean_peak" => Some(Statistic::MeanPeak),
            "max" => Some(Statistic::Max),
            "std" => Some(Statistic::Std),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Words for a table or an axis.
    pub fn describe(self) -> &'static str {
        match self {
            Statistic::Mean => "mean",
            Statistic::MeanPeak => "mean failure peak",
            Statistic::Max => "maximum",
            Statistic::Std => "standard deviation",
        }
    }
}

/// Which load a statistic is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// The ice load: the resistance −F_x, N (the default).
    Ice,
    /// One of loads.csv's six components ([`COMPONENTS`]), N or N·m, in the tank's axes.
    Load(usize),
}

impl Component {
    pub fn parse(s: &str) -> Option<Self> {
        if s == "ice" || s.is_empty() {
            return Some(Component::Ice);
        }
        COMPONENTS.iter().position(|c| *c == s).map(Component::Load)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Component::Ice => "ice",
            Component::Load(k) => COMPONENTS[k],
        }
    }

    pub fn is_moment(self) -> bool {
        matches!(self, Component::Load(k) if k >= 3)
    }

    /// The SI unit of the component.
    pub fn unit(self) -> &'static str {
        if self.is_moment() { "N·m" } else { "N" }
    }
}

impl Serialize for Component {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// What a suite's runs are compared with.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// A measured file (`test,statistic,value,unit[,source][,component]`): the one the suite
    /// names, or the one given on the command line.
    Measured(Option<PathBuf>),
    /// Lindqvist's mean ice resistance, computed from each case's inputs.
    Lindqvist,
    /// No reference: the suite reports the spread of its runs (e.g. several ice fields).
    None,
}

/// One test of a suite.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteTest {
    pub id: String,
    /// The case file, resolved against the suite's folder.
    pub case: PathBuf,
    pub group: String,
    /// Overrides of this test (after the suite's).
    pub sets: Vec<String>,
}

/// A validation suite (`cases/cssrc/suite.toml`).
#[derive(Clone, Debug, PartialEq)]
pub struct Suite {
    pub name: String,
    pub description: Option<String>,
    pub path: PathBuf,
    pub reference: Reference,
    /// The statistic a computed reference (or none) is compared on; a measured file names its
    /// own per test.
    pub statistic: Statistic,
    /// The case key the suite varies (e.g. `structure.speed`) and its axis label.
    pub varied: Option<(String, String)>,
    /// Overrides of every test.
    pub sets: Vec<String>,
    pub tests: Vec<SuiteTest>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: String,
    description: Option<String>,
    reference: String,
    measured: Option<String>,
    statistic: Option<String>,
    varied: Option<String>,
    varied_label: Option<String>,
    #[serde(default)]
    set: Vec<String>,
    test: Vec<TestFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TestFile {
    id: String,
    case: String,
    group: String,
    #[serde(default)]
    set: Vec<String>,
}

/// Reads a suite file; every error names the file and the key.
pub fn load_suite(path: &Path) -> Result<Suite, CaseError> {
    let text = std::fs::read_to_string(path).map_err(|e| CaseError::new(path, "-", format!("cannot read: {e}")))?;
    let value: toml::Value = toml::from_str(&text).map_err(|e| CaseError::new(path, "-", e.message().to_string()))?;
    let f: SuiteFile = serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        let message = e.into_inner().to_string();
        let message = message.split(" in `").next().unwrap_or(&message).to_string();
        CaseError::new(path, if key == "." { "-".into() } else { key }, message)
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let reference = match f.reference.as_str() {
        "measured" => Reference::Measured(f.measured.as_ref().map(|m| dir.join(m))),
        "lindqvist" => Reference::Lindqvist,
        "none" => Reference::None,
        other => {
            return Err(CaseError::new(
                path,
                "reference",
                format!("`{other}` is not a reference: give \"measured\", \"lindqvist\" or \"none\""),
            ));
        }
    };
    if f.measured.is_some() && reference != Reference::Measured(f.measured.as_ref().map(|m| dir.join(m))) {
        return Err(CaseError::new(path, "measured", "a measured file goes with reference = \"measured\""));
    }
    let statistic = match &f.statistic {
        None => Statistic::Mean,
        Some(s) => Statistic::parse(s).ok_or_else(|| {
            CaseError::new(path, "statistic", format!("`{s}` is not a statistic: one of {:?}", Statistic::NAMES))
        })?,
    };
    if reference == Reference::Lindqvist && statistic != Statistic::Mean {
        return Err(CaseError::new(path, "statistic", "Lindqvist's formula gives the mean resistance: use \"mean\""));
    }
    if f.test.is_empty() {
        return Err(CaseError::new(path, "test", "a suite needs at least one [[test]]"));
    }
    let mut tests = Vec::new();
    for (i, t) in f.test.into_iter().enumerate() {
        if tests.iter().any(|o: &SuiteTest| o.id == t.id) {
            return Err(CaseError::new(path, format!("test[{i}].id"), format!("test `{}` is listed twice", t.id)));
        }
        let bad_id = t.id.is_empty() || t.id.contains(|c: char| !(c.is_ascii_alphanumeric() || "-_.".contains(c)));
        if bad_id {
            return Err(CaseError::new(
                path,
                format!("test[{i}].id"),
                format!("`{}`: an id is letters, digits, - _ . (it names the run's folder)", t.id),
            ));
        }
        let case = dir.join(&t.case);
        if !case.is_file() {
            return Err(CaseError::new(path, format!("test[{i}].case"), format!("no case file {}", case.display())));
        }
        tests.push(SuiteTest { id: t.id, case, group: t.group, sets: t.set });
    }
    let varied = f.varied.map(|k| {
        let label = f.varied_label.unwrap_or_else(|| k.clone());
        (k, label)
    });
    Ok(Suite {
        name: f.name,
        description: f.description,
        path: path.to_path_buf(),
        reference,
        statistic,
        varied,
        sets: f.set,
        tests,
    })
}

/// The value of a dotted key in a case's final table, as a number.
pub fn table_number(table: &toml::Table, key: &str) -> Option<f64> {
    let mut parts = key.split('.');
    let mut v = table.get(parts.next()?)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// One row of a measured file, in SI units.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeasuredRow {
    /// Line in the file (1-based).
    pub line: u64,
    pub test: String,
    pub statistic: Statistic,
    pub component: Component,
    /// N or N·m.
    pub value: f64,
    /// The unit as written.
    pub unit: String,
    pub source: Option<String>,
}

/// A bad measured file: where and what.
#[derive(Debug, thiserror::Error)]
#[error("{}, line {line}: {message}", file.display())]
pub struct MeasuredError {
    pub file: PathBuf,
    pub line: u64,
    pub message: String,
}

/// Columns a measured file may have.
pub const MEASURED_COLUMNS: [&str; 6] = ["test", "statistic", "value", "unit", "source", "component"];

/// The factor to SI of a unit written in a measured file, for a force or a moment.
fn unit_factor(unit: &str, moment: bool) -> Option<f64> {
    let u: String = unit.chars().filter(|c| !c.is_whitespace() && *c != '·' && *c != '*' && *c != '.').collect();
    match (u.as_str(), moment) {
        ("N", false) => Some(1.0),
        ("kN", false) => Some(1e3),
        ("Nm", true) => Some(1.0),
        ("kNm", true) => Some(1e3),
        _ => None,
    }
}

/// Reads a measured file: CSV with a header naming the columns `test,statistic,value,unit`
/// and optionally `source` and `component`; lines starting with `#` are comments. Values are
/// converted to SI (N, N·m). Every error names the line.
pub fn read_measured(path: &Path) -> Result<Vec<MeasuredRow>, MeasuredError> {
    let fail = |line: u64, message: String| MeasuredError { file: path.to_path_buf(), line, message };
    // Comments are skipped here rather than by the reader, so that positions count every line
    // of the file.
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(path)
        .map_err(|e| fail(0, format!("cannot read: {e}")))?;
    let mut records = reader.records().filter(|r| {
        r.as_ref().map_or(true, |r| !(r.get(0).is_some_and(|f| f.starts_with('#')) || r.iter().all(str::is_empty)))
    });
    let header = match records.next() {
        Some(Ok(h)) => h,
        Some(Err(e)) => return Err(fail(e.position().map_or(0, |p| p.line()), e.to_string())),
        None => {
            return Err(fail(1, "empty: the header test,statistic,value,unit[,source][,component] is missing".into()));
        }
    };
    let header_line = header.position().map_or(1, |p| p.line());
    let mut index = BTreeMap::new();
    for (k, name) in header.iter().enumerate() {
        if !MEASURED_COLUMNS.contains(&name) {
            return Err(fail(header_line, format!("unknown column `{name}`: the columns are {MEASURED_COLUMNS:?}")));
        }
        if index.insert(name.to_string(), k).is_some() {
            return Err(fail(header_line, format!("column `{name}` twice")));
        }
    }
    for need in &MEASURED_COLUMNS[..4] {
        if !index.contains_key(*need) {
            return Err(fail(
                header_line,
                format!("no `{need}` column: the header is test,statistic,value,unit[,source][,component]"),
            ));
        }
    }
    let mut rows: Vec<MeasuredRow> = Vec::new();
    for record in records {
        let record = record.map_err(|e| fail(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != header.len() {
            return Err(fail(line, format!("{} fields, the header has {}", record.len(), header.len())));
        }
        let get = |c: &str| index.get(c).map(|&k| record[k].to_string());
        let test = get("test").unwrap_or_default();
        if test.is_empty() {
            return Err(fail(line, "no test id".into()));
        }
        let stat = get("statistic").unwrap_or_default();
        let statistic = Statistic::parse(&stat)
            .ok_or_else(|| fail(line, format!("`{stat}` is not a statistic: one of {:?}", Statistic::NAMES)))?;
        let comp = get("component").unwrap_or_default();
        let component = Component::parse(&comp).ok_or_else(|| {
            fail(
                line,
                format!(
                    "`{comp}` is not a component: `ice` (the resistance −F_x, the default) or one of {COMPONENTS:?}"
                ),
            )
        })?;
        let raw = get("value").unwrap_or_default();
        let value: f64 = raw
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| fail(line, format!("value `{raw}` is not a number")))?;
        let unit = get("unit").unwrap_or_default();
        let factor = unit_factor(&unit, component.is_moment()).ok_or_else(|| {
            let valid = if component.is_moment() { "N·m or kN·m" } else { "N or kN" };
            fail(line, format!("unit `{unit}` for {}: give {valid}", component.as_str()))
        })?;
        if let Some(first) = rows.iter().find(|r| r.test == test && r.component == component) {
            return Err(fail(
                line,
                format!("test `{test}` ({}) is already given on line {}: one statistic per test", comp, first.line),
            ));
        }
        let source = get("source").filter(|s| !s.is_empty());
        rows.push(MeasuredRow { line, test, statistic, component, value: value * factor, unit, source });
    }
    Ok(rows)
}

/// The simulated statistic of a run and its 95 % interval where one exists (the mean's from
/// the autocorrelation, the mean peak's across events); else why the run has none.
pub fn simulated(s: &Summary, statistic: Statistic, component: Component) -> Result<(f64, Option<[f64; 2]>), String> {
    let (mean, mean_ci95, mean_peak, mean_peak_ci95, max, std) = match component {
        Component::Ice => {
            let l = &s.ice_load_n;
            (l.mean, l.mean_ci95, l.mean_peak, l.mean_peak_ci95, l.max, l.std)
        }
        Component::Load(k) => {
            let c = s
                .load
                .get(COMPONENTS[k])
                .ok_or_else(|| format!("the run has no statistics of {}", component.as_str()))?;
            (c.mean, c.mean_ci95, c.mean_peak, c.mean_peak_ci95, c.max, c.std)
        }
    };
    Ok(match statistic {
        Statistic::Mean => (mean, mean_ci95),
        Statistic::MeanPeak => {
            let peak = mean_peak.ok_or_else(|| {
                let [t0, t1] = s.window_s;
                format!(
                    "the peak rule `run.peaks = \"{}\"` found no failure peak of {} in the window {t0:.2}–{t1:.2} s, \
                     so the run has no mean peak: compare `mean` or `max` (`icetank stats` of the run, with --plot, \
                     shows the load and the peaks found)",
                    s.peak_rule.name(),
                    component.as_str()
                )
            })?;
            (peak, mean_peak_ci95)
        }
        Statistic::Max => (max, None),
        Statistic::Std => (std, None),
    })
}

/// One test compared.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    pub test: String,
    pub group: String,
    /// The suite's varied key's value in this test's case.
    pub varied: Option<f64>,
    pub statistic: Statistic,
    pub component: Component,
    pub unit: &'static str,
    /// The run's statistic; `None` where the run has none ([`Row::not_comparable`] says why).
    pub simulated: Option<f64>,
    pub simulated_ci95: Option<[f64; 2]>,
    /// Why the run has no value of the statistic (e.g. no failure peak for a mean peak): the
    /// test is listed and left out of the means.
    pub not_comparable: Option<String>,
    pub reference: Option<f64>,
    /// Where the reference came from (the measured file's line and source, or "Lindqvist").
    pub reference_source: Option<String>,
    /// (simulated − reference) / reference.
    pub relative_error: Option<f64>,
    pub run: PathBuf,
}

/// A group of tests (e.g. one cylinder diameter).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Group {
    pub group: String,
    pub tests: usize,
    /// Tests with a reference.
    pub compared: usize,
    /// Mean of |relative error| over the compared tests.
    pub mean_abs_error: Option<f64>,
    /// The spread of the simulated statistic across the group's tests that have one (e.g. ice
    /// fields); `None` where none has.
    pub simulated_mean: Option<f64>,
    pub simulated_std: Option<f64>,
    /// Student-t 95 % interval of the mean across the group's tests (two tests or more).
    pub simulated_mean_ci95: Option<[f64; 2]>,
}

/// A suite compared with its references.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validation {
    pub suite: String,
    pub preset: Option<String>,
    /// "measured FILE", "lindqvist" or "none".
    pub reference: String,
    pub rows: Vec<Row>,
    pub groups: Vec<Group>,
    pub mean_abs_error: Option<f64>,
    pub warnings: Vec<String>,
    pub units: String,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Fills each row's relative error and summarises the groups (in the order they first
/// appear) and the whole suite.
pub fn compare(
    suite: &str,
    preset: Option<String>,
    reference: String,
    mut rows: Vec<Row>,
    warnings: Vec<String>,
) -> Validation {
    for r in rows.iter_mut() {
        r.relative_error = r.simulated.zip(r.reference.filter(|v| *v != 0.0)).map(|(s, v)| (s - v) / v);
    }
    let mut names: Vec<String> = Vec::new();
    for r in &rows {
        if !names.contains(&r.group) {
            names.push(r.group.clone());
        }
    }
    let groups = names
        .into_iter()
        .map(|g| {
            let members: Vec<&Row> = rows.iter().filter(|r| r.group == g).collect();
            let errors: Vec<f64> = members.iter().filter_map(|r| r.relative_error).map(f64::abs).collect();
            let sims: Vec<f64> = members.iter().filter_map(|r| r.simulated).collect();
            let n = sims.len();
            let m = (n > 0).then(|| mean(&sims));
            let sd = m.map(|m| {
                if n > 1 { (sims.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 }
            });
            let ci = m.zip(sd).filter(|_| n > 1).map(|(m, sd)| {
                let half = student_t_975(n - 1) * sd / (n as f64).sqrt();
                [m - half, m + half]
            });
            Group {
                group: g,
                tests: members.len(),
                compared: errors.len(),
                mean_abs_error: (!errors.is_empty()).then(|| mean(&errors)),
                simulated_mean: m,
                simulated_std: sd,
                simulated_mean_ci95: ci,
            }
        })
        .collect();
    let all: Vec<f64> = rows.iter().filter_map(|r| r.relative_error).map(f64::abs).collect();
    Validation {
        suite: suite.to_string(),
        preset,
        reference,
        mean_abs_error: (!all.is_empty()).then(|| mean(&all)),
        rows,
        groups,
        warnings,
        units: "SI: N, N·m; relative errors as fractions (0.142 = 14.2 %)".into(),
    }
}

impl Validation {
    /// The line a script reads: `12 tests: mean |error| 14.2 % (cylinder 11.0 %, plate 19.8 %)`;
    /// without references, the spread of each group; and the tests that were not comparable.
    pub fn summary_line(&self) -> String {
        let n = self.rows.len();
        let tests = if n == 1 { "1 test".to_string() } else { format!("{n} tests") };
        let missing: Vec<&str> =
            self.rows.iter().filter(|r| r.not_comparable.is_some()).map(|r| r.test.as_str()).collect();
        let not_comparable = if missing.is_empty() {
            String::new()
        } else {
            format!("; {} not comparable ({})", missing.len(), missing.join(", "))
        };
        match self.mean_abs_error {
            Some(e) => {
                let parts: Vec<String> = self
                    .groups
                    .iter()
                    .filter_map(|g| g.mean_abs_error.map(|ge| format!("{} {:.1} %", g.group, 100.0 * ge)))
                    .collect();
                let compared = self.rows.iter().filter(|r| r.relative_error.is_some()).count();
                let of = if compared < n { format!(" ({compared} with a reference)") } else { String::new() };
                format!("{tests}{of}: mean |error| {:.1} % ({}){not_comparable}", 100.0 * e, parts.join(", "))
            }
            None => {
                let parts: Vec<String> = self
                    .groups
                    .iter()
                    .map(|g| {
                        let unit = self.rows.iter().find(|r| r.group == g.group).map_or("N", |r| r.unit);
                        match g.simulated_mean.zip(g.simulated_std) {
                            Some((m, sd)) => {
                                let spread = if m != 0.0 { 100.0 * sd / m.abs() } else { 0.0 };
                                let with = self.rows.iter().filter(|r| r.group == g.group && r.simulated.is_some());
                                format!(
                                    "{}: {m:.4} {unit}, std {sd:.4} {unit} ({spread:.1} %) across {}",
                                    g.group,
                                    with.count()
                                )
                            }
                            None => format!("{}: no value", g.group),
                        }
                    })
                    .collect();
                format!("{tests}: no reference; {}{not_comparable}", parts.join("; "))
            }
        }
    }

    pub fn to_csv(&self) -> String {
        let f = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
        let mut out = String::from(
            "test,group,varied,statistic,component,unit,simulated,simulated_ci95_lo,simulated_ci95_hi,reference,\
             relative_error,reference_source,run,not_comparable\n",
        );
        for r in &self.rows {
            out += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                csv_field(&r.test),
                csv_field(&r.group),
                f(r.varied),
                r.statistic.as_str(),
                r.component.as_str(),
                r.unit,
                f(r.simulated),
                f(r.simulated_ci95.map(|c| c[0])),
                f(r.simulated_ci95.map(|c| c[1])),
                f(r.reference),
                f(r.relative_error),
                csv_field(r.reference_source.as_deref().unwrap_or("")),
                csv_field(&r.run.display().to_string()),
                csv_field(r.not_comparable.as_deref().unwrap_or("")),
            );
        }
        out += "\n# mean |relative error| per group and overall\ngroup,tests,compared,mean_abs_relative_error,\
                simulated_mean,simulated_std\n";
        for g in &self.groups {
            out += &format!(
                "{},{},{},{},{},{}\n",
                csv_field(&g.group),
                g.tests,
                g.compared,
                f(g.mean_abs_error),
                f(g.simulated_mean),
                f(g.simulated_std)
            );
        }
        let compared = self.rows.iter().filter(|r| r.relative_error.is_some()).count();
        out += &format!("overall,{},{compared},{},,\n", self.rows.len(), f(self.mean_abs_error));
        out
    }

    pub fn to_markdown(&self) -> String {
        let dash = |v: Option<f64>| v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "–".into());
        let pct = |v: Option<f64>| v.map(|x| format!("{:+.1} %", 100.0 * x)).unwrap_or_else(|| "–".into());
        let mut out = format!(
            "# Validation: {}{}\n\nReference: {}. Statistics over each run's window (docs/validation.md); 95 % \
             intervals of the mean from the history's autocorrelation, of the mean peak across failure events.\n\n",
            self.suite,
            self.preset.as_ref().map(|p| format!(" (preset {p})")).unwrap_or_default(),
            self.reference
        );
        out += "| test | group | varied | statistic | simulated | 95 % interval | reference | error |\n";
        out += "|---|---|---|---|---|---|---|---|\n";
        for r in &self.rows {
            let what = match r.component {
                Component::Ice => r.statistic.describe().to_string(),
                c => format!("{} of {}", r.statistic.describe(), c.as_str()),
            };
            out += &format!(
                "| {} | {} | {} | {what} | {} | {} | {} | {} |\n",
                r.test,
                r.group,
                r.varied.map(|v| format!("{v}")).unwrap_or_else(|| "–".into()),
                r.simulated.map(|v| format!("{v:.2} {}", r.unit)).unwrap_or_else(|| "not comparable".into()),
                r.simulated_ci95.map(|c| format!("{:.2}–{:.2}", c[0], c[1])).unwrap_or_else(|| "–".into()),
                r.reference.map(|v| format!("{v:.2} {}", r.unit)).unwrap_or_else(|| "–".into()),
                pct(r.relative_error),
            );
        }
        out += "\n| group | tests | mean \\|error\\| | simulated mean | std across tests | 95 % of the mean |\n";
        out += "|---|---|---|---|---|---|\n";
        for g in &self.groups {
            out += &format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                g.group,
                g.tests,
                g.mean_abs_error.map(|e| format!("{:.1} %", 100.0 * e)).unwrap_or_else(|| "–".into()),
                dash(g.simulated_mean),
                dash(g.simulated_std),
                g.simulated_mean_ci95.map(|c| format!("{:.2}–{:.2}", c[0], c[1])).unwrap_or_else(|| "–".into()),
            );
        }
        out += &format!("\n{}\n", self.summary_line());
        for r in &self.rows {
            if let Some(why) = &r.not_comparable {
                out += &format!("\nNot comparable: {}: {why}\n", r.test);
            }
        }
        for w in &self.warnings {
            out += &format!("\nWarning: {w}\n");
        }
        out
    }
}

/// A CSV field, quoted when it holds a comma or a quote.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(test: &str, group: &str, sim: f64, reference: Option<f64>) -> Row {
        Row {
            test: test.into(),
            group: group.into(),
            varied: None,
            statistic: Statistic::Mean,
            component: Component::Ice,
            unit: "N",
            simulated: Some(sim),
            simulated_ci95: None,
            not_comparable: None,
            reference,
            reference_source: None,
            relative_error: None,
            run: PathBuf::new(),
        }
    }

    #[test]
    fn known_errors_are_reproduced_exactly() {
        // Invented numbers: +10 %, −20 % in one group, +5 % in the other, one test without a
        // reference (left out of the means).
        let rows = vec![
            row("a", "cylinder", 110.0, Some(100.0)),
            row("b", "cylinder", 40.0, Some(50.0)),
            row("c", "plate", 21.0, Some(20.0)),
            row("d", "plate", 30.0, None),
        ];
        let v = compare("synthetic", None, "measured".into(), rows, vec![]);
        let e: Vec<Option<f64>> = v.rows.iter().map(|r| r.relative_error).collect();
        assert!((e[0].unwrap() - 0.10).abs() < 1e-15 && (e[1].unwrap() + 0.20).abs() < 1e-15);
        assert!((e[2].unwrap() - 0.05).abs() < 1e-15 && e[3].is_none());
        assert!((v.groups[0].mean_abs_error.unwrap() - 0.15).abs() < 1e-15);
        assert!((v.groups[1].mean_abs_error.unwrap() - 0.05).abs() < 1e-15);
        assert_eq!(v.groups[1].compared, 1);
        assert!((v.mean_abs_error.unwrap() - 0.35 / 3.0).abs() < 1e-15);
        assert_eq!(
            v.summary_line(),
            "4 tests (3 with a reference): mean |error| 11.7 % (cylinder 15.0 %, plate 5.0 %)"
        );
        let csv = v.to_csv();
        assert!(csv.contains("a,cylinder,,mean,ice,N,110.000000,,,100.000000,0.100000,"), "{csv}");
        assert!(v.to_markdown().contains("| b | cylinder | – | mean | 40.00 N | – | 50.00 N | -20.0 % |"));
    }

    #[test]
    fn a_test_without_the_statistic_is_listed_and_left_out_of_the_means() {
        let mut none = row("e", "plate", 0.0, Some(25.0));
        none.simulated = None;
        none.not_comparable = Some("no failure peak".into());
        let rows = vec![row("a", "cylinder", 110.0, Some(100.0)), row("c", "plate", 21.0, Some(20.0)), none];
        let v = compare("synthetic", None, "measured".into(), rows, vec![]);
        assert_eq!(v.rows[2].relative_error, None);
        let plate = &v.groups[1];
        assert_eq!((plate.tests, plate.compared, plate.simulated_mean), (2, 1, Some(21.0)));
        assert!((v.mean_abs_error.unwrap() - 0.075).abs() < 1e-15);
        assert_eq!(
            v.summary_line(),
            "3 tests (2 with a reference): mean |error| 7.5 % (cylinder 10.0 %, plate 5.0 %); 1 not comparable (e)"
        );
        assert!(v.to_csv().contains("e,plate,,mean,ice,N,,,,25.000000,,,,no failure peak\n"), "{}", v.to_csv());
        let md = v.to_markdown();
        assert!(md.contains("| e | plate | – | mean | not comparable | – | 25.00 N | – |"), "{md}");
        assert!(md.contains("Not comparable: e: no failure peak"), "{md}");
        // A group of which no test has the statistic has no mean.
        let mut only = row("e", "plate", 0.0, None);
        only.simulated = None;
        only.not_comparable = Some("no failure peak".into());
        let v = compare("fields", None, "none".into(), vec![only], vec![]);
        assert_eq!((v.groups[0].simulated_mean, v.groups[0].simulated_std), (None, None));
        assert_eq!(v.summary_line(), "1 test: no reference; plate: no value; 1 not comparable (e)");
    }

    #[test]
    fn without_a_reference_the_spread_across_runs_is_reported() {
        let rows =
            vec![row("s1", "broken", 40.0, None), row("s2", "broken", 44.0, None), row("s3", "broken", 48.0, None)];
        let v = compare("fields", None, "none".into(), rows, vec![]);
        let g = &v.groups[0];
        assert_eq!((g.simulated_mean, g.simulated_std), (Some(44.0), Some(4.0)));
        let ci = g.simulated_mean_ci95.unwrap();
        // t(2) = 4.303: 44 ± 4.303 · 4/√3.
        assert!(((ci[1] - 44.0) / (4.302_652_729_911_275 * 4.0 / 3f64.sqrt()) - 1.0).abs() < 1e-3, "{ci:?}");
        assert!(
            v.summary_line().starts_with("3 tests: no reference; broken: 44.0000 N, std 4.0000 N (9.1 %) across 3")
        );
    }

    fn write(name: &str, text: &str) -> PathBuf {
        let dir = tempfile::tempdir().unwrap().keep();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn a_measured_file_is_read_in_si_with_comments() {
        let p = write(
            "m.csv",
            "# invented values\ntest,statistic,value,unit,source\n101,mean,0.052,kN,made up\n# a comment\n402,mean_peak,131.5,N,\n",
        );
        let rows = read_measured(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[0].test.as_str(), rows[0].statistic, rows[0].value), ("101", Statistic::Mean, 52.0));
        assert_eq!(rows[0].source.as_deref(), Some("made up"));
        assert_eq!((rows[1].line, rows[1].statistic, rows[1].source.clone()), (5, Statistic::MeanPeak, None));
        let m = write("moment.csv", "test,statistic,value,unit,component\nx,max,2,kN·m,my\n");
        let r = read_measured(&m).unwrap();
        assert_eq!((r[0].component, r[0].value), (Component::Load(4), 2000.0));
    }

    #[test]
    fn bad_measured_files_are_refused_with_the_line() {
        let cases = [
            ("test,statistic,value,unit\n101,median,3,N\n", 2, "median"),
            ("test,statistic,value,unit\n# c\n101,mean,abc,N\n", 3, "abc"),
            ("test,statistic,value,unit\n101,mean,3,lbf\n", 2, "lbf"),
            ("test,statistic,value,unit\n101,mean,3,N\n101,max,4,N\n", 3, "line 2"),
            ("test,statistic,value\n101,mean,3\n", 1, "unit"),
            ("test,statistic,value,unit,colour\n", 1, "colour"),
            ("test,statistic,value,unit\n101,mean,3\n", 2, "3 fields"),
            ("test,statistic,value,unit,component\n101,mean,3,N,fq\n", 2, "fq"),
            ("test,statistic,value,unit,component\n101,mean,3,N,mz\n", 2, "N·m"),
        ];
        for (text, line, needle) in cases {
            let e = read_measured(&write("bad.csv", text)).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.to_string().contains(needle), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_suite_names_its_errors_by_key() {
        let dir = tempfile::tempdir().unwrap().keep();
        std::fs::write(dir.join("a.toml"), "").unwrap();
        let suite = |text: &str| {
            let p = dir.join("suite.toml");
            std::fs::write(&p, text).unwrap();
            load_suite(&p)
        };
        let ok = suite(
            "name = \"s\"\nreference = \"lindqvist\"\nvaried = \"ice.thickness\"\n[[test]]\nid = \"h1\"\ncase = \"a.toml\"\ngroup = \"g\"\n",
        )
        .unwrap();
        assert_eq!((ok.tests.len(), ok.reference.clone(), ok.statistic), (1, Reference::Lindqvist, Statistic::Mean));
        assert_eq!(ok.tests[0].case, dir.join("a.toml"));
        let bad = [
            (
                "name = \"s\"\nreference = \"basin\"\n[[test]]\nid = \"a\"\ncase = \"a.toml\"\ngroup = \"g\"\n",
                "reference",
            ),
            (
                "name = \"s\"\nreference = \"none\"\n[[test]]\nid = \"a\"\ncase = \"b.toml\"\ngroup = \"g\"\n",
                "test[0].case",
            ),
            (
                "name = \"s\"\nreference = \"none\"\n[[test]]\nid = \"a\"\ncase = \"a.toml\"\ngroup = \"g\"\n[[test]]\nid = \"a\"\ncase = \"a.toml\"\ngroup = \"g\"\n",
                "test[1].id",
            ),
            ("name = \"s\"\nreference = \"none\"\n[[test]]\nid = \"a\"\ncase = \"a.toml\"\n", "test[0]"),
            (
                "name = \"s\"\nreference = \"lindqvist\"\nstatistic = \"max\"\n[[test]]\nid = \"a\"\ncase = \"a.toml\"\ngroup = \"g\"\n",
                "statistic",
            ),
        ];
        for (text, key) in bad {
            let e = suite(text).unwrap_err();
            assert!(e.key.starts_with(key), "{text}: {e:?}");
        }
    }

    /// Connected regions (4-neighbours) of pixels of exactly `c`.
    fn regions(img: &image::RgbImage, c: plotters::style::RGBColor) -> usize {
        let (w, h) = img.dimensions();
        let hit = |x: u32, y: u32| img.get_pixel(x, y).0 == [c.0, c.1, c.2];
        let mut seen = vec![false; (w * h) as usize];
        let mut n = 0;
        for start in 0..w * h {
            if seen[start as usize] || !hit(start % w, start / w) {
                continue;
            }
            n += 1;
            let mut stack = vec![start];
            seen[start as usize] = true;
            while let Some(k) = stack.pop() {
                let (x, y) = (k % w, k / w);
                let next = [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)];
                for (nx, ny) in next {
                    if nx < w && ny < h && !seen[(ny * w + nx) as usize] && hit(nx, ny) {
                        seen[(ny * w + nx) as usize] = true;
                        stack.push(ny * w + nx);
                    }
                }
            }
        }
        n
    }

    #[test]
    fn the_plots_show_one_marker_per_test_and_group() {
        use crate::plots::{ComparedPoint, GROUP_COLOURS, plot_parity, plot_trends};
        let groups = vec!["cylinder".to_string(), "plate".to_string()];
        let p = |group, x, reference: f64, simulated, ci: Option<[f64; 2]>| ComparedPoint {
            group,
            x,
            reference: Some(reference),
            simulated,
            ci95: ci,
        };
        let points = [
            p(0, 0.05, 40.0, 44.0, Some([40.0, 48.0])),
            p(0, 0.10, 90.0, 80.0, Some([75.0, 85.0])),
            p(0, 0.15, 140.0, 150.0, None),
            p(1, 0.05, 60.0, 66.0, Some([62.0, 70.0])),
            p(1, 0.15, 115.0, 105.0, None),
            // No reference: not on the parity plot.
            ComparedPoint { reference: None, ..p(1, 0.10, 0.0, 90.0, None) },
        ];
        let dir = tempfile::tempdir().unwrap();
        let parity = dir.path().join("parity.png");
        plot_parity(&parity, &groups, &points, "mean ice load (N)", "synthetic").unwrap();
        let img = image::open(&parity).unwrap().to_rgb8();
        // Each test's marker (with its error bar) and the group's legend sample.
        assert_eq!(regions(&img, GROUP_COLOURS[0]), 3 + 1);
        assert_eq!(regions(&img, GROUP_COLOURS[1]), 2 + 1);
        let trends = dir.path().join("trends.png");
        plot_trends(&trends, &groups, &points, "speed (m/s)", "mean ice load (N)", "synthetic").unwrap();
        let img = image::open(&trends).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (1000, 700));
        for c in &GROUP_COLOURS[..2] {
            assert!(regions(&img, *c) > 0);
        }
        assert_eq!(regions(&img, GROUP_COLOURS[2]), 0);
    }
}

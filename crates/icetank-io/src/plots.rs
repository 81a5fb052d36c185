//! Pictures: the load history, snapshots of the ice around the structure, and the comparison
//! plots of `repeat` and `sweep`. Drawn with plotters into PNG, text in DejaVu Sans (embedded,
//! so no system fonts are needed).

use crate::error::IoError;
use crate::report::LoadHistory;
use icetank_core::World;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> IoError + '_ {
    move |e| IoError::Other(format!("{}: cannot draw: {e:?}", path.display()))
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// The legend sample of a line series: a short stroke in its colour.
fn legend_line<C: Color + Copy + 'static>(color: C) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
}

type Chart2d<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The legend box every plot uses, at `position`.
fn draw_legend<'a, 'b: 'a>(
    chart: &mut Chart2d<'a, 'b>,
    position: SeriesLabelPosition,
    path: &Path,
) -> Result<(), IoError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(position)
        .draw()
        .map_err(err(path))
}

/// loads.png: F_x, F_y, F_z against tow time, the statistics window shaded and the mean ice
/// load of the window marked.
type TimeChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart over tow time with its caption, axes and mesh drawn.
fn time_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    (t0, t1): (f64, f64),
    (y0, y1): (f64, f64),
    y_desc: &str,
    path: &Path,
) -> Result<TimeChart<'a, 'b>, IoError> {
    let e = err(path);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(&e)?;
    chart.configure_mesh().x_desc("tow time (s)").y_desc(y_desc).label_style(("sans-serif", 16)).draw().map_err(&e)?;
    Ok(chart)
}

/// loads.png with the mean of the ice load and its peaks in the window marked.
pub fn plot_loads_with_peaks(
    path: &Path,
    h: &LoadHistory,
    window: [f64; 2],
    rule: &icetank_core::analysis::stats::PeakRule,
    title: &str,
) -> Result<(), IoError> {
    let span = icetank_core::analysis::stats::window(&h.times, window[0], window[1]);
    let t = &h.times[span.clone()];
    let resistance: Vec<f64> = h.components[0][span].iter().map(|f| -f).collect();
    let peaks: Vec<(f64, f64)> =
        icetank_core::analysis::stats::peaks(t, &resistance, rule).into_iter().map(|k| (t[k], resistance[k])).collect();
    let mean = (!resistance.is_empty()).then(|| resistance.iter().sum::<f64>() / resistance.len() as f64);
    plot_loads(path, h, window, mean, &peaks, title)
}

pub fn plot_loads(
    path: &Path,
    h: &LoadHistory,
    window: [f64; 2],
    mean_fx: Option<f64>,
    peaks: &[(f64, f64)],
    title: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (y0, y1) = range(h.components[..3].iter().flatten().copied().chain([0.0]));
    let mut chart = time_chart(
        &root,
        title,
        range(h.times.iter().copied()),
        (y0, y1),
        "load of the ice on the structure (N)",
        path,
    )?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(window[0], y0), (window[1], y1)],
            RGBColor(255, 220, 120).mix(0.25).filled(),
        )))
        .map_err(&e)?
        .label(format!("statistics window {:.2}–{:.2} s", window[0], window[1]))
        .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], RGBColor(255, 220, 120).filled()));
    let colours = [RGBColor(200, 30, 30), RGBColor(30, 120, 30), RGBColor(30, 60, 200)];
    for (k, name) in ["F_x", "F_y", "F_z"].iter().enumerate() {
        let c = colours[k];
        chart
            .draw_series(LineSeries::new(
                h.times.iter().copied().zip(h.components[k].iter().copied()),
                c.stroke_width(1),
            ))
            .map_err(&e)?
            .label(format!("{name} (N)"))
            .legend(legend_line(c));
    }
    if !peaks.is_empty() {
        chart
            .draw_series(peaks.iter().map(|&(t, f)| Circle::new((t, -f), 5, BLACK.stroke_width(2))))
            .map_err(&e)?
            .label(format!("{} peaks of the ice load (failure events)", peaks.len()))
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    }
    if let Some(m) = mean_fx {
        chart
            .draw_series(DashedLineSeries::new(vec![(window[0], -m), (window[1], -m)], 10, 6, BLACK.stroke_width(2)))
            .map_err(&e)?
            .label(format!("mean F_x in window: {:.3} N (ice load {:.3} N)", -m, m))
            .legend(legend_line(BLACK));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerLeft, path)?;
    root.present().map_err(&e)
}

/// Colour of an element by its intact-bond fraction: white-blue intact ice to dark red rubble.
/// energy.png: the budget of the ice over tow time (work, dissipated, kinetic, elastic, the
/// change of potential energy and the residual), J.
pub fn plot_energy(path: &Path, h: &crate::report::EnergyHistory, title: &str) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let series = [
        ("work_j", "work of the structures", RGBColor(0, 0, 0)),
        ("dissipated_j", "dissipated", RGBColor(200, 30, 30)),
        ("fracture_j", "of which fracture", RGBColor(230, 140, 30)),
        ("crushing_j", "of which crushing", RGBColor(150, 90, 40)),
        ("kinetic_j", "kinetic", RGBColor(30, 60, 200)),
        ("elastic_j", "elastic", RGBColor(30, 140, 30)),
        ("potential_j", "potential (change)", RGBColor(140, 60, 160)),
        ("residual_j", "residual", RGBColor(120, 120, 120)),
    ];
    let Some(t) = h.column("time_s") else {
        return Err(IoError::Other(format!("{}: energy.csv has no time_s column", path.display())));
    };
    let y = range(series.iter().filter_map(|(c, _, _)| h.column(c)).flatten().copied().chain([0.0]));
    let mut chart = time_chart(&root, title, range(t.iter().copied()), y, "energy since the tow started (J)", path)?;
    for (column, label, c) in series {
        if let Some(v) = h.column(column) {
            chart
                .draw_series(LineSeries::new(t.iter().copied().zip(v.iter().copied()), c.stroke_width(2)))
                .map_err(&e)?
                .label(label)
                .legend(legend_line(c));
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    root.present().map_err(&e)
}

fn bond_colour(fraction: f64) -> RGBColor {
    let f = fraction.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * f) as u8;
    if f > 0.5 {
        let g = (f - 0.5) * 2.0;
        RGBColor(
            (250.0 + (190.0 - 250.0) * g) as u8,
            (170.0 + (215.0 - 170.0) * g) as u8,
            (60.0 + (245.0 - 60.0) * g) as u8,
        )
    } else {
        RGBColor(lerp(120.0, 500.0).min(250), lerp(10.0, 340.0).min(170), lerp(20.0, 120.0).min(60))
    }
}

/// A snapshot: top view and side view of the ice around the structure at tow time `t`,
/// elements coloured by their intact-bond fraction, the structure drawn in grey.
pub fn plot_snapshot(path: &Path, world: &World, t: f64, title: &str) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let p = &world.particles;
    let n = p.len();
    let mut initial = vec![0u32; n];
    for k in 0..world.bonds.len() {
        initial[world.bonds.a[k] as usize] += 1;
        initial[world.bonds.b[k] as usize] += 1;
    }
    let intact = world.bonds.intact_per_particle(n);
    let centre = world.structures.first().map(|s| s.position).unwrap_or_default();
    let (x0, x1) = (centre.x - 0.5, centre.x + 1.0);
    let (y0, y1) = (centre.y - 0.45, centre.y + 0.45);
    let (z0, z1) = (-0.25, 0.2);
    let root = BitMapBackend::new(path, (1200, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(&format!("{title} — t = {t:.2} s"), ("sans-serif", 24)).map_err(&e)?;
    let (top, side) = root.split_vertically(760);
    let colour_of = |i: usize| {
        let f = if initial[i] > 0 { intact[i] as f64 / initial[i] as f64 } else { 0.0 };
        bond_colour(f)
    };
    // Order: draw lower elements first so the surface shows on top.
    let mut order: Vec<usize> = (0..n)
        .filter(|&i| {
            let x = p.positions[i];
            x.x > x0 && x.x < x1 && x.y > y0 && x.y < y1 && p.kinds[i] != icetank_core::particles::ParticleKind::Crushed
        })
        .collect();
    order.sort_by(|&a, &b| p.positions[a].z.total_cmp(&p.positions[b].z));
    for (area, vertical, (v0, v1), label) in [(top, false, (y0, y1), "y (m)"), (side, true, (z0, z1), "z (m)")] {
        let mut chart = ChartBuilder::on(&area)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .caption(
                if vertical { "side view (elements with |y − y_s| < 0.1 m)" } else { "top view" },
                ("sans-serif", 16),
            )
            .build_cartesian_2d(x0..x1, v0..v1)
            .map_err(&e)?;
        chart.configure_mesh().x_desc("x (m)").y_desc(label).disable_mesh().draw().map_err(&e)?;
        let px_per_m = (area.dim_in_pixel().0 as f64 - 80.0) / (x1 - x0);
        let pick = |i: &usize| !vertical || (p.positions[*i].y - centre.y).abs() < 0.1;
        let elems: Vec<usize> = if vertical {
            let mut v: Vec<usize> = order.iter().copied().filter(pick).collect();
            v.sort_by(|&a, &b| p.positions[b].y.total_cmp(&p.positions[a].y));
            v
        } else {
            order.clone()
        };
        chart
            .draw_series(elems.iter().map(|&i| {
                let x = p.positions[i];
                let r = ((p.radii[i] * px_per_m).round() as i32).max(1);
                let c = if vertical { (x.x, x.z) } else { (x.x, x.y) };
                Circle::new(c, r, colour_of(i).filled())
            }))
            .map_err(&e)?;
        if vertical {
            chart
                .draw_series(LineSeries::new(vec![(x0, 0.0), (x1, 0.0)], RGBColor(60, 120, 220).stroke_width(1)))
                .map_err(&e)?;
        }
        for s in &world.structures {
            let polys = s.mesh.triangles.iter().enumerate().filter_map(|(ti, tri)| {
                let (a, b, c) = s.mesh.corners(tri);
                let pts: Vec<(f64, f64)> = [a, b, c]
                    .iter()
                    .map(|v| {
                        let w = *v + s.position;
                        if vertical { (w.x, w.z) } else { (w.x, w.y) }
                    })
                    .collect();
                // Faces seen edge-on add nothing; draw upward faces from the top, side faces from the side.
                let nrm = s.mesh.normals[ti];
                let keep =
                    if vertical { nrm.y.abs() > 0.2 || nrm.z.abs() > 0.9 } else { nrm.z > 0.1 || nrm.z.abs() < 0.1 };
                keep.then(|| Polygon::new(pts, RGBColor(90, 90, 90).mix(0.5).filled()))
            });
            chart.draw_series(polys).map_err(&e)?;
        }
    }
    root.present().map_err(&e)
}

/// Several histories overlaid (repeat).
pub fn plot_overlay(
    path: &Path,
    series: &[(String, Vec<f64>, Vec<f64>)],
    window: [f64; 2],
    title: &str,
    y_desc: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (t0, t1) = range(series.iter().flat_map(|s| s.1.iter().copied()));
    let (y0, y1) = range(series.iter().flat_map(|s| s.2.iter().copied()).chain([0.0]));
    let mut chart = time_chart(&root, title, (t0, t1), (y0, y1), y_desc, path)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(window[0], y0), (window[1], y1)],
            RGBColor(255, 220, 120).mix(0.25).filled(),
        )))
        .map_err(&e)?;
    for (k, (name, t, v)) in series.iter().enumerate() {
        let c = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(t.iter().copied().zip(v.iter().copied()), c.stroke_width(1)))
            .map_err(&e)?
            .label(name.clone())
            .legend(legend_line(c));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    root.present().map_err(&e)
}

/// Mean resistance against a swept value, with ±1 std bars, and an optional reference curve.
/// Sweep plot: `points` are (x, mean, interval low, interval high).
pub fn plot_sweep(
    path: &Path,
    points: &[(f64, f64, f64, f64)],
    reference: Option<(&str, Vec<(f64, f64)>)>,
    title: &str,
    x_desc: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (x0, x1) = range(points.iter().map(|p| p.0).chain(reference.iter().flat_map(|r| r.1.iter().map(|p| p.0))));
    let (y0, y1) = range(
        points
            .iter()
            .flat_map(|p| [p.2, p.3])
            .chain([0.0])
            .chain(reference.iter().flat_map(|r| r.1.iter().map(|p| p.1))),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("mean ice resistance −F_x (N)")
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(&e)?;
    if let Some((name, curve)) = reference {
        chart
            .draw_series(LineSeries::new(curve, BLUE.stroke_width(2)))
            .map_err(&e)?
            .label(name.to_string())
            .legend(legend_line(BLUE));
    }
    chart
        .draw_series(points.iter().map(|&(x, m, lo, hi)| ErrorBar::new_vertical(x, lo, m, hi, RED.filled(), 10)))
        .map_err(&e)?;
    chart
        .draw_series(points.iter().map(|&(x, m, _, _)| Circle::new((x, m), 5, RED.filled())))
        .map_err(&e)?
        .label("icetank (mean over the window, 95 % interval of the mean)")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    root.present().map_err(&e)
}

/// One resolution of a calibration study: what the virtual tests gave at `layers` layers.
pub struct ResolutionPoint {
    pub layers: u32,
    pub flexural_pa: f64,
    pub compressive_pa: Option<f64>,
    pub bending_modulus_pa: f64,
    pub compression_modulus_pa: Option<f64>,
}

/// The resolution study: strengths (top) and effective moduli (bottom) against the layers
/// through the thickness, with the measured values of the model ice as dashed lines.
pub fn plot_resolution(
    path: &Path,
    points: &[ResolutionPoint],
    measured: &[(&str, f64)],
    title: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1000, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(&e)?;
    let (top, bottom) = root.split_vertically(450);
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.layers as f64), b.max(p.layers as f64)));
    let (x0, x1) = if lo.is_finite() { (lo - 0.3, hi + 0.3) } else { (0.0, 1.0) };
    type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);
    let panel = |area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
                 y_desc: &str,
                 series: Vec<Series>,
                 lines: &[(&str, f64)]|
     -> Result<(), IoError> {
        let (y0, y1) =
            range(series.iter().flat_map(|s| s.2.iter().map(|p| p.1)).chain(lines.iter().map(|l| l.1)).chain([0.0]));
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc("layers through the thickness")
            .y_desc(y_desc)
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(&e)?;
        for (name, color, pts) in series {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(&e)?
                .label(name.to_string())
                .legend(legend_line(color));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled()))).map_err(&e)?;
        }
        for (k, (name, v)) in lines.iter().enumerate() {
            let color = Palette99::pick(k + 3).to_rgba();
            let dash = DashedLineSeries::new(vec![(x0, *v), (x1, *v)], 10, 6, color.stroke_width(2));
            chart.draw_series(dash).map_err(&e)?.label(name.to_string()).legend(legend_line(color));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
        Ok(())
    };
    let kpa = |v: f64| v / 1e3;
    let mpa = |v: f64| v / 1e6;
    let mut strengths: Vec<Series> = vec![(
        "σ_f, the method's flexural test",
        RED,
        points.iter().map(|p| (p.layers as f64, kpa(p.flexural_pa))).collect(),
    )];
    let sc: Vec<(f64, f64)> =
        points.iter().filter_map(|p| p.compressive_pa.map(|c| (p.layers as f64, kpa(c)))).collect();
    if !sc.is_empty() {
        strengths.push(("σ_c, uniaxial compression", BLUE, sc));
    }
    let lines: Vec<(&str, f64)> = measured.iter().map(|&(n, v)| (n, kpa(v))).collect();
    panel(&top, "strength (kPa)", strengths, &lines)?;
    let mut moduli: Vec<Series> = vec![(
        "E, the method's (bending slope or plate test)",
        RED,
        points.iter().map(|p| (p.layers as f64, mpa(p.bending_modulus_pa))).collect(),
    )];
    let ec: Vec<(f64, f64)> =
        points.iter().filter_map(|p| p.compression_modulus_pa.map(|c| (p.layers as f64, mpa(c)))).collect();
    if !ec.is_empty() {
        moduli.push(("E from the compression slope", BLUE, ec));
    }
    panel(&bottom, "effective modulus (MPa)", moduli, &[])?;
    root.present().map_err(&e)
}

/// The curve of a virtual material test: `y` against `x`, with its peak marked.
pub fn plot_curve(path: &Path, points: &[(f64, f64)], x_desc: &str, y_desc: &str, title: &str) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(&e)?;
    let (x0, x1) = range(points.iter().map(|p| p.0).chain([0.0]));
    let (y0, y1) = range(points.iter().map(|p| p.1).chain([0.0]));
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&e)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).label_style(("sans-serif", 16)).draw().map_err(&e)?;
    chart.draw_series(LineSeries::new(points.iter().copied(), BLUE.stroke_width(2))).map_err(&e)?;
    if let Some(peak) = points.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1)) {
        chart.draw_series([Circle::new(peak, 6, RED.filled())]).map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// Colours of a comparison's groups, in order (none of them black or grey, which the guide
/// lines use).
pub const GROUP_COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Draws the markers of group `g` (circle, triangle, square, diamond, then again; filled or
/// hollow, in the group's colour), with a legend entry when `label` is given.
fn draw_markers<'a, 'b: 'a>(
    chart: &mut Chart2d<'a, 'b>,
    g: usize,
    at: Vec<(f64, f64)>,
    filled: bool,
    label: Option<String>,
    path: &Path,
) -> Result<(), IoError> {
    let c = GROUP_COLOURS[g % GROUP_COLOURS.len()];
    let style = if filled { c.filled() } else { c.stroke_width(2) };
    // One arm per element type: plotters draws a series of one concrete element.
    // The element is written once and instantiated for data and for legend coordinates.
    macro_rules! draw {
        ($p:ident => $make:expr) => {{
            let anno = chart.draw_series(at.iter().map(|&$p| $make)).map_err(err(path))?;
            if let Some(l) = label {
                anno.label(l).legend(move |(x, y)| {
                    let $p = (x + 10, y);
                    $make
                });
            }
        }};
    }
    match (g / GROUP_COLOURS.len() + g) % 4 {
        0 => draw!(p => Circle::new(p, 6, style)),
        1 => draw!(p => TriangleMarker::new(p, 8, style)),
        2 => draw!(p => EmptyElement::at(p) + Rectangle::new([(-6, -6), (6, 6)], style)),
        _ => draw!(p => EmptyElement::at(p) + Polygon::new(vec![(0, -8), (8, 0), (0, 8), (-8, 0)], style)),
    }
    Ok(())
}

/// One test in a comparison plot.
#[derive(Clone, Copy, Debug)]
pub struct ComparedPoint {
    /// Index into the groups.
    pub group: usize,
    /// The suite's varied value (trends).
    pub x: f64,
    pub reference: Option<f64>,
    pub simulated: f64,
    pub ci95: Option<[f64; 2]>,
}

/// Simulated against reference: the 1:1 line, ±10 % (dashed) and ±20 % (dotted), one marker
/// and colour per group, error bars from the 95 % intervals. Tests without a reference are
/// left out.
pub fn plot_parity(
    path: &Path,
    groups: &[String],
    points: &[ComparedPoint],
    axis: &str,
    title: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let with_ref: Vec<(ComparedPoint, f64)> = points.iter().filter_map(|p| p.reference.map(|r| (*p, r))).collect();
    let top = with_ref
        .iter()
        .flat_map(|(p, r)| [*r, p.simulated, p.ci95.map_or(0.0, |c| c[1])])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(0.0..top, 0.0..top)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc(format!("reference {axis}"))
        .y_desc(format!("icetank {axis}"))
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(&e)?;
    // Each guide ends where it leaves the square (a line past the edge is not drawn at all).
    let line = |f: f64| vec![(0.0, 0.0), (top / f.max(1.0), f * top / f.max(1.0))];
    chart
        .draw_series(LineSeries::new(line(1.0), BLACK.stroke_width(2)))
        .map_err(&e)?
        .label("1:1")
        .legend(legend_line(BLACK));
    let grey = RGBColor(110, 110, 110);
    for (k, f) in [0.9, 1.1].into_iter().enumerate() {
        let s = chart.draw_series(DashedLineSeries::new(line(f), 8, 5, grey.stroke_width(1))).map_err(&e)?;
        if k == 0 {
            s.label("±10 %").legend(legend_line(grey));
        }
    }
    let light = RGBColor(170, 170, 170);
    for (k, f) in [0.8, 1.2].into_iter().enumerate() {
        let s = chart
            .draw_series(DottedLineSeries::new(line(f), 0, 4, move |c| Circle::new(c, 1, light.filled())))
            .map_err(&e)?;
        if k == 0 {
            s.label("±20 %").legend(legend_line(light));
        }
    }
    for (g, name) in groups.iter().enumerate() {
        let members: Vec<&(ComparedPoint, f64)> = with_ref.iter().filter(|(p, _)| p.group == g).collect();
        if members.is_empty() {
            continue;
        }
        let c = GROUP_COLOURS[g % GROUP_COLOURS.len()];
        chart
            .draw_series(members.iter().filter_map(|(p, r)| {
                p.ci95.map(|ci| ErrorBar::new_vertical(*r, ci[0], p.simulated, ci[1], c.stroke_width(2), 10))
            }))
            .map_err(&e)?;
        draw_markers(
            &mut chart,
            g,
            members.iter().map(|(p, r)| (*r, p.simulated)).collect(),
            true,
            Some(name.clone()),
            path,
        )?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    root.present().map_err(&e)
}

/// The statistic against the suite's varied parameter: per group, icetank as a solid line with
/// filled markers and 95 % error bars, the reference as a dashed line with hollow markers.
pub fn plot_trends(
    path: &Path,
    groups: &[String],
    points: &[ComparedPoint],
    x_desc: &str,
    y_desc: &str,
    title: &str,
) -> Result<(), IoError> {
    fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (x0, x1) = range(points.iter().map(|p| p.x));
    let (y0, y1) = range(
        points
            .iter()
            .flat_map(|p| [Some(p.simulated), p.reference, p.ci95.map(|c| c[0]), p.ci95.map(|c| c[1])])
            .flatten()
            .chain([0.0]),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(85)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&e)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).label_style(("sans-serif", 16)).draw().map_err(&e)?;
    for (g, name) in groups.iter().enumerate() {
        let mut members: Vec<&ComparedPoint> = points.iter().filter(|p| p.group == g && p.x.is_finite()).collect();
        if members.is_empty() {
            continue;
        }
        members.sort_by(|a, b| a.x.total_cmp(&b.x));
        let c = GROUP_COLOURS[g % GROUP_COLOURS.len()];
        chart
            .draw_series(LineSeries::new(members.iter().map(|p| (p.x, p.simulated)), c.stroke_width(2)))
            .map_err(&e)?;
        chart
            .draw_series(members.iter().filter_map(|p| {
                p.ci95.map(|ci| ErrorBar::new_vertical(p.x, ci[0], p.simulated, ci[1], c.stroke_width(1), 8))
            }))
            .map_err(&e)?;
        let sims = members.iter().map(|p| (p.x, p.simulated)).collect();
        draw_markers(&mut chart, g, sims, true, Some(format!("{name}: icetank")), path)?;
        let refs: Vec<(f64, f64)> = members.iter().filter_map(|p| p.reference.map(|r| (p.x, r))).collect();
        if !refs.is_empty() {
            chart.draw_series(DashedLineSeries::new(refs.clone(), 8, 5, c.stroke_width(2))).map_err(&e)?;
            draw_markers(&mut chart, g, refs, false, Some(format!("{name}: reference")), path)?;
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    root.present().map_err(&e)
}

//! Draws the parametric Wass bow (paper Table 6) in plan, profile and front view:
//! `cargo run --release -p icetank-io --example hull_picture -- docs/wass-bow.png`.

use icetank_core::structures::shapes::WassBow;
use plotters::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "wass-bow.png".into());
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    let mesh = WassBow::paper().mesh();
    let root = BitMapBackend::new(&out, (1500, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "new Wass bow (Table 6): L 0.96 m, B 0.40/0.46 m, D 0.30 m, T 0.18 m, φ 24°, α 84°, β 52°",
        ("sans-serif", 20),
    )?;
    let panels = root.split_evenly((1, 3));
    type View = (&'static str, fn(glam::DVec3) -> (f64, f64), (f64, f64), (f64, f64), &'static str, &'static str);
    let views: [View; 3] = [
        ("plan (from above)", |v| (v.x, v.y), (-1.0, 0.35), (-0.35, 0.35), "x (m)", "y (m)"),
        ("profile (from the side)", |v| (v.x, v.z), (-1.0, 0.35), (-0.25, 0.2), "x (m)", "z (m)"),
        ("front view (from ahead)", |v| (v.y, v.z), (-0.35, 0.35), (-0.25, 0.2), "y (m)", "z (m)"),
    ];
    for (panel, (title, project, xr, yr, xd, yd)) in panels.iter().zip(views) {
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart.configure_mesh().x_desc(xd).y_desc(yd).draw()?;
        for t in &mesh.triangles {
            let (a, b, c) = mesh.corners(t);
            let pts: Vec<(f64, f64)> = [a, b, c, a].iter().map(|v| project(*v)).collect();
            chart.draw_series(std::iter::once(PathElement::new(pts, RGBColor(60, 60, 60).mix(0.4))))?;
        }
        if title.starts_with("profile") || title.starts_with("front") {
            chart.draw_series(LineSeries::new(vec![(xr.0, 0.0), (xr.1, 0.0)], BLUE.stroke_width(2)))?;
        }
    }
    root.present()?;
    println!("{out}");
    Ok(())
}

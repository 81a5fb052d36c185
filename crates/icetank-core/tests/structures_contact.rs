//! Sphere–triangle contact and structure loads (issue: structures in the ice).

mod common;

use common::*;
use icetank_core::lattice::{add_bonded_sites, hcp_cells};
use icetank_core::particles::ParticleKind;
use icetank_core::structures::mesh::TriMesh;
use icetank_core::structures::{Motion, Structure, shapes};
use icetank_core::{Vec3, World};
use std::f64::consts::PI;
use std::io::Write;

/// A flat square grid of n × n cells of size h, two triangles each, at z = 0 (open surface),
/// optionally bent down by `bend` radians for x > 0 (a convex ridge along the y axis).
fn grid_mesh(n: usize, h: f64, bend: f64) -> TriMesh {
    let mut v = Vec::new();
    let half = n as f64 * h / 2.0;
    for j in 0..=n {
        for i in 0..=n {
            let x = i as f64 * h - half;
            let z = if x > 0.0 { -x * bend.tan() } else { 0.0 };
            v.push(Vec3::new(x, j as f64 * h - half, z));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut t = Vec::new();
    for j in 0..n {
        for i in 0..n {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::from_indexed(v, t).0
}

fn resting_load(at: Vec3) -> (f64, f64, u32) {
    let r = 0.01;
    let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
    w.params.background_damping = 30.0;
    let mesh = grid_mesh(8, 0.05, 0.0);
    w.structures.push(Structure::new("floor", mesh, Vec3::ZERO, Motion::Fixed, 0.15));
    sphere(&mut w, at + Vec3::new(0.0, 0.0, r), r, ParticleKind::Free);
    // Contact damping (e = 0.3) settles it within 400 steps, to the last bits of the weight.
    w.run_steps(2_000).unwrap();
    let weight = w.particles.masses[0] * 9.81;
    let s = &w.structures[0];
    let features = s.outputs.iter().filter(|o| o.in_contact).count() as u32;
    (-s.load.force.z, weight, features)
}

#[test]
fn sphere_on_faces_edges_and_vertices_carries_exactly_its_weight() {
    // Cell corners at multiples of 0.05 m: a face point, a shared edge and a shared vertex
    // (six triangles meet there).
    for (name, at) in [
        ("face", Vec3::new(0.0166, 0.0333, 0.0)),
        ("edge", Vec3::new(0.025, 0.0, 0.0)),
        ("diagonal edge", Vec3::new(0.025, 0.025, 0.0)),
        ("vertex", Vec3::new(0.0, 0.0, 0.0)),
    ] {
        let (load, weight, n) = resting_load(at);
        assert_eq!(n, 1, "{name}: one sphere in contact");
        assert!((load / weight - 1.0).abs() < 1e-9, "{name}: carries {load} N for a weight of {weight} N");
    }
}

#[test]
fn normal_force_is_continuous_across_a_shared_convex_edge() {
    let r = 0.01;
    // Undamped (e = 1): the elastic force alone, so only geometry can make it jump.
    let mut w = world(1e-5, Vec3::ZERO, 1e9, 0.2, 1.0);
    let mesh = grid_mesh(8, 0.02, 5f64.to_radians());
    w.structures.push(Structure::new("ridge", mesh, Vec3::ZERO, Motion::Fixed, 0.0));
    let i = sphere(&mut w, Vec3::new(-0.03, 0.003, r - 2e-3), r, ParticleKind::Prescribed);
    w.particles.velocities[i] = Vec3::new(0.5, 0.0, 0.0);
    let mut history = Vec::new();
    for _ in 0..10_000 {
        w.step().unwrap();
        history.push((w.particles.positions[0].x, w.structures[0].load.force.length()));
    }
    let jumps: Vec<(f64, f64)> = history.windows(2).map(|p| (p[1].0, (p[1].1 - p[0].1).abs())).collect();
    let on_slope = jumps.iter().filter(|(x, _)| *x > 0.005 && *x < 0.018).map(|j| j.1).fold(0.0, f64::max);
    let near_edge = jumps.iter().filter(|(x, _)| x.abs() < 0.005).map(|j| j.1).fold(0.0, f64::max);
    assert!(on_slope > 0.0);
    assert!(near_edge <= 1.01 * on_slope, "jump at the edge {near_edge} vs slope {on_slope}");
    // And the force is never doubled: at most the flat-part force.
    let flat = history.iter().find(|h| h.0 < -0.015).unwrap().1;
    assert!(history.iter().all(|h| h.1 <= flat * (1.0 + 1e-9)));
}

#[test]
fn faceted_cylinder_pushes_like_the_exact_cylinder() {
    let r = 0.01;
    let rc = 0.1;
    let overlap = 2e-4;
    for angle_deg in [0.0f64, 0.1, 7.3, 45.0, 90.0] {
        let mut w = world(1e-5, Vec3::ZERO, 1e9, 0.2, 0.3);
        let mesh = shapes::cylinder(2.0 * rc, -0.05, 0.05, 1024);
        w.structures.push(Structure::new("cylinder", mesh, Vec3::ZERO, Motion::Fixed, 0.15));
        let a = angle_deg.to_radians();
        let dist = rc + r - overlap;
        sphere(&mut w, Vec3::new(dist * a.cos(), dist * a.sin(), 0.0), r, ParticleKind::Prescribed);
        w.step().unwrap();
        let f = w.structures[0].load.force.length();
        let exact = PI * E * r * overlap;
        assert!((f / exact - 1.0).abs() < 0.01, "at {angle_deg}°: {f} vs exact {exact}");
        let dir = w.structures[0].load.force.normalize();
        assert!(dir.dot(Vec3::new(-a.cos(), -a.sin(), 0.0)) > 0.9999, "pushes radially");
    }
}

fn slide_on_mesh(theta_deg: f64, mu: f64) -> (f64, f64) {
    let r = 0.01;
    let th = theta_deg.to_radians();
    let g = 9.81;
    let mut w = world(2e-6, Vec3::new(g * th.sin(), 0.0, -g * th.cos()), 1e12, 0.2, 0.3);
    let mesh = grid_mesh(4, 0.5, 0.0);
    w.structures.push(Structure::new("incline", mesh, Vec3::ZERO, Motion::Fixed, mu));
    bonded_triangle(&mut w, r);
    sliding_acceleration(&mut w)
}

#[test]
fn friction_on_a_mesh_incline_sticks_and_slides_at_coulomb_limit() {
    let mu: f64 = 0.15;
    let critical = mu.atan().to_degrees();
    let (_, v) = slide_on_mesh(critical - 2.0, mu);
    assert!(v.abs() < 1e-4, "sticks: v = {v}");
    let theta = critical + 10.0;
    let (a, _) = slide_on_mesh(theta, mu);
    let th = theta.to_radians();
    let expect = 9.81 * (th.sin() - mu * th.cos());
    assert!((a / expect - 1.0).abs() < 0.02, "a = {a} vs {expect}");
}

/// A bonded sheet with a clamped far end and a mesh cylinder towed into its free edge.
fn towed_cylinder_world() -> World {
    let r = 0.008;
    let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 40e3, 0.2, 0.3);
    w.bond_parameters.damping_ratio = 0.05;
    w.water = Some(icetank_core::water::Water::default());
    let sites = hcp_cells(25, 8, r, 2);
    add_bonded_sites(&mut w.particles, &mut w.bonds, &sites, r, 2, 920.0, 0.0, Vec3::new(0.0, 0.0, -0.02), 0);
    let (x_max, y_max) = w.particles.positions.iter().fold((0.0f64, 0.0f64), |(a, b), p| (a.max(p.x), b.max(p.y)));
    for i in 0..w.particles.len() {
        let p = w.particles.positions[i];
        if p.x > x_max - 3.0 * r || p.y < 3.0 * r || p.y > y_max - 3.0 * r {
            w.particles.kinds[i] = ParticleKind::Clamped;
        }
    }
    let mesh = shapes::cylinder(0.08, -0.1, 0.1, 48);
    let motion = Motion::Tow { velocity: Vec3::new(0.5, 0.0, 0.0), start: 0.0, ramp: 0.01 };
    w.structures.push(Structure::new("cylinder", mesh, Vec3::new(-0.042, 0.5 * y_max, 0.0), motion, 0.15));
    w
}

#[test]
fn structure_load_is_minus_the_sum_of_forces_on_spheres() {
    let mut w = towed_cylinder_world();
    let mut checked = 0;
    for _ in 0..3_000 {
        w.step().unwrap();
        let s = &w.structures[0];
        let (mut f, mut m) = (Vec3::ZERO, Vec3::ZERO);
        for (k, o) in s.outputs.iter().enumerate() {
            if o.in_contact {
                f += o.force;
                let _ = k;
                m += o.moment_on_structure;
            }
        }
        if s.load.contacts > 0 {
            checked += 1;
            assert!((s.load.force + f).length() <= 1e-12 * f.length().max(1e-12), "{} vs {}", s.load.force, f);
            assert_eq!(s.load.moment, m);
        }
    }
    assert!(checked > 100);
}

#[test]
fn towed_cylinder_breaks_the_sheet_and_meets_resistance() {
    let mut w = towed_cylinder_world();
    let dir = tempfile_dir();
    let path = dir.join("loads.csv");
    let mut file = std::fs::File::create(&path).unwrap();
    writeln!(file, "time_s,fx_n,fy_n,fz_n,mx_nm,my_nm,mz_nm,contacts").unwrap();
    for k in 0..6_000 {
        w.step().unwrap();
        if k % 10 == 0 {
            let l = w.structures[0].load;
            writeln!(
                file,
                "{},{},{},{},{},{},{},{}",
                w.time, l.force.x, l.force.y, l.force.z, l.moment.x, l.moment.y, l.moment.z, l.contacts
            )
            .unwrap();
        }
    }
    drop(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<Vec<f64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    assert!(rows.len() == 600);
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    let in_contact: Vec<&Vec<f64>> = rows.iter().filter(|r| r[7] > 0.0).collect();
    assert!(in_contact.len() > 100, "the cylinder reached the ice");
    let mean_fx = in_contact.iter().map(|r| r[1]).sum::<f64>() / in_contact.len() as f64;
    assert!(mean_fx < 0.0, "the ice resists a +x tow: mean F_x = {mean_fx}");
    assert!(w.broken > 0, "bonds broke");
    std::fs::remove_dir_all(dir).ok();
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("icetank-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn panel_forces_book_the_whole_normal_load() {
    let r = 0.01;
    let mut w = world(2e-5, Vec3::new(0.0, 0.0, -9.81), 1e9, 0.2, 0.3);
    w.params.background_damping = 30.0;
    let mut s = Structure::new("floor", grid_mesh(8, 0.05, 0.0), Vec3::ZERO, Motion::Fixed, 0.15);
    s.panel_forces = Some(vec![0.0; s.mesh.triangles.len()]);
    w.structures.push(s);
    sphere(&mut w, Vec3::new(0.0166, 0.0333, r), r, ParticleKind::Free);
    sphere(&mut w, Vec3::new(-0.1, -0.1, r), r, ParticleKind::Free);
    // Contact damping (e = 0.3) settles it within 400 steps, to the last bits of the weight.
    w.run_steps(2_000).unwrap();
    let s = &w.structures[0];
    let panels = s.panel_forces.as_ref().unwrap();
    let total: f64 = panels.iter().sum();
    assert!((total / -s.load.force.z - 1.0).abs() < 1e-9, "panels {total} vs load {}", s.load.force.z);
    assert_eq!(panels.iter().filter(|f| **f > 0.0).count(), 2, "one loaded panel per sphere");
}

/// A structure's candidates depend on the positions alone, not on where the grid binned the
/// elements: an element that has moved (less than half the skin, as between rebuilds) out of a
/// cell the search would not visit, to within R + margin of a triangle, is found through the
/// old grid as through a new one (and the GPU's search, which has no grid, finds the same).
#[test]
fn candidates_through_an_old_grid_are_those_through_a_new_one() {
    use icetank_core::neighbour::CellGrid;
    let (r, skin) = (0.01, 0.002);
    let (margin, cell) = (2.0 * skin, 2.0 * r + skin);
    // The element was binned just below the cell boundary at x = 3 cells, moved 0.9 of half the
    // skin across it; the triangle's box, grown by r + margin, starts just above the boundary.
    let binned = Vec3::new(3.0 * cell - 0.0005, 0.0, 0.0);
    let now = binned + Vec3::new(0.45 * skin, 0.0, 0.0);
    let face_x = 3.0 * cell + 0.0002 + r + margin;
    let corners = vec![Vec3::new(face_x, -0.05, -0.05), Vec3::new(face_x, 0.05, -0.05), Vec3::new(face_x, 0.0, 0.05)];
    let (mesh, _) = TriMesh::from_indexed(corners, vec![[0, 1, 2]]);
    let still = Motion::Tow { velocity: Vec3::ZERO, start: 0.0, ramp: 0.0 };
    let mut s = Structure::new("plate", mesh, Vec3::ZERO, still, 0.1);
    // Two more elements, far from the face, span the grid from the origin to six cells.
    let far = Vec3::new(6.0 * cell, 0.0, 0.0);
    let (old, new) = ([binned, Vec3::ZERO, far], [now, Vec3::ZERO, far]);
    let (radii, labels) = ([r, r, r], [0, 1, 2]);
    assert!(face_x - now.x < r + margin, "the element is within r + margin of the face");
    let old_grid = CellGrid::build(&old, cell);
    assert_ne!(old_grid.coords_of(binned)[0], old_grid.coords_of(Vec3::new(face_x - r - margin, 0.0, 0.0))[0]);
    // A search of the old grid's cells alone misses it.
    s.find_candidates(&old_grid, &new, &radii, &labels, margin, 0.0);
    assert!(s.candidates.active.is_empty(), "the old grid's cells of the box do not hold it");
    s.find_candidates(&old_grid, &new, &radii, &labels, margin, 0.5 * skin);
    let through_old = (s.candidates.active.clone(), s.candidates.triangles.clone());
    s.find_candidates(&CellGrid::build(&new, cell), &new, &radii, &labels, margin, 0.5 * skin);
    assert_eq!(through_old, (vec![0], vec![0]));
    assert_eq!(through_old, (s.candidates.active.clone(), s.candidates.triangles.clone()));
}

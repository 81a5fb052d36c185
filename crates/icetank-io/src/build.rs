//! From a case to a world: the tank, the ice, the structure, water and the run plan.

use crate::case::{IceKind, LoadedCase, StructureKind, TimeStep};
use crate::error::{CaseError, IoError};
use icetank_core::lattice::floes::{FieldRequest, generate_field};
use icetank_core::lattice::{add_bonded_sites, hcp_block, layers_for_radius, radius_for_layers, thickness_of};
use icetank_core::math::GRAVITY;
use icetank_core::particles::ParticleKind;
use icetank_core::structures::mesh::TriMesh;
use icetank_core::structures::{Motion, Structure, shapes};
use icetank_core::water::Water;
use icetank_core::{ContactMaterial, Plane, Vec3, World, WorldParameters};
use serde::Serialize;

/// Derived facts of a built case (what `icetank check` prints).
#[derive(Clone, Debug, Serialize)]
pub struct BuildInfo {
    pub radius_m: f64,
    pub layers: u32,
    /// Real lattice thickness, m.
    pub thickness_m: f64,
    pub n_particles: usize,
    pub n_bonds: usize,
    pub n_floes: usize,
    pub ice_concentration: Option<f64>,
    pub dt_s: f64,
    pub dt_critical_s: f64,
    pub steps: u64,
    /// Characteristic length of the sheet, m, and the modulus used.
    pub characteristic_length_m: f64,
    pub characteristic_modulus_pa: f64,
    /// Distances from the structure's path to each clamped band, m.
    pub clamp_distances_m: Vec<(String, f64)>,
    /// Tow time at which the structure is fully in the ice, s.
    pub fully_in_ice_s: f64,
    pub window_s: [f64; 2],
    /// Tow time at which the structure's front at the ice's depth reaches the ice edge, s
    /// (geometric estimate; None for a structure that never reaches it).
    pub first_contact_s: Option<f64>,
    /// Time from the first contact until the widest section at the ice's depth reaches the
    /// edge, s: the structure is fully engaged then.
    pub engage_s: f64,
    pub memory_bytes: u64,
    /// Element modulus E_p the run uses, Pa (given, or fitted to a measured modulus).
    pub element_modulus_pa: f64,
    /// Bond strengths the run uses, Pa (given, or calibrated).
    pub bond_normal_strength_pa: f64,
    pub bond_shear_strength_pa: f64,
    /// The calibration behind them, when the case asked for one, with its cache file and
    /// whether it came from the cache.
    pub calibration: Option<CalibrationInfo>,
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct CalibrationInfo {
    #[serde(flatten)]
    pub record: crate::material::CalibrationRecord,
    pub cache_file: std::path::PathBuf,
    pub from_cache: bool,
}

/// The time line of a run, in tow time (0 when the tow starts; settling is before it).
#[derive(Clone, Debug, Serialize)]
pub struct RunPlan {
    pub settle: f64,
    pub duration: f64,
    pub sample_interval: f64,
    pub frame_interval: f64,
    pub snapshot_times: Vec<f64>,
    pub window: [f64; 2],
    /// True when the case gives run.window; else the summary starts the window at the first
    /// contact seen in the run plus `engage`.
    pub window_given: bool,
    /// See [`BuildInfo::engage_s`].
    pub engage: f64,
    /// Geometric first contact, s.
    pub first_contact: Option<f64>,
    /// Concentration the broken-ice field reached (fraction; None for level ice), for the summary.
    pub ice_concentration: Option<f64>,
}

pub struct Built {
    pub world: World,
    pub info: BuildInfo,
    pub plan: RunPlan,
}

/// Element radius, m, and layers through the thickness of a validated case.
pub fn resolution(c: &crate::case::Case) -> (f64, u32) {
    let ice = &c.ice;
    match (ice.layers, ice.radius) {
        (Some(n), _) => (radius_for_layers(ice.thickness, n), n),
        (None, Some(r)) => (r, layers_for_radius(ice.thickness, r)),
        _ => unreachable!("validated"),
    }
}

/// Builds the world of a case. A run.dt above the critical estimate is refused unless
/// `force` is set.
pub fn build(lc: &LoadedCase, force: bool) -> Result<Built, IoError> {
    let c = &lc.case;
    let ice = &c.ice;
    let m = &ice.material;
    let mut warnings = Vec::new();
    let (radius, layers) = resolution(c);
    let thickness = thickness_of(radius, layers);
    let tank = &c.tank;
    let resolved = crate::material::resolve_bonds(c, radius, layers)?;
    let bond_parameters = resolved.bonds;
    // E_p as given, or as a modulus target fitted it: the contacts' and the bonds' one modulus.
    let material = ContactMaterial {
        modulus: bond_parameters.modulus,
        poisson: m.poisson,
        friction: m.friction,
        restitution: m.restitution,
        crushing_strength: ice.crushing_strength(),
    };
    let params = WorldParameters {
        dt: 1.0,
        skin: 0.2 * radius,
        bounds: Some((
            Vec3::new(-0.2, -tank.width / 2.0 - 0.2, -tank.depth - 0.2),
            // Elements may fly above the water (rubble thrown up by the structure) but not
            // through the walls or the floor; 10 m up is a blow-up.
            Vec3::new(tank.length + 0.2, tank.width / 2.0 + 0.2, 10.0),
        )),
        ..Default::default()
    };
    let mut world = World::new(params, bond_parameters, material);
    world.water = Some(Water {
        density: tank.water_density,
        level: 0.0,
        drag_vertical: c.water.drag_vertical,
        drag_horizontal: c.water.drag_horizontal,
        drag_rotational: c.water.drag_rotational,
        current: Vec3::ZERO,
    });
    let wf = tank.wall_friction;
    let (l, w) = (tank.length, tank.width);
    for (point, normal) in [
        (Vec3::new(0.0, 0.0, -tank.depth), Vec3::Z),
        (Vec3::new(0.0, 0.0, 0.0), Vec3::X),
        (Vec3::new(l, 0.0, 0.0), -Vec3::X),
        (Vec3::new(0.0, -w / 2.0, 0.0), Vec3::Y),
        (Vec3::new(0.0, w / 2.0, 0.0), -Vec3::Y),
    ] {
        world.planes.push(Plane { point, normal, friction: wf });
    }

    // Ice, floating near its Archimedes draft.
    let ice_width = ice.width.unwrap_or(w);
    let bottom = -ice.density / tank.water_density * thickness;
    let mut n_floes = 0;
    let mut concentration = None;
    match ice.kind {
        IceKind::Level => {
            let sites = hcp_block(ice.length, ice_width, radius, layers);
            add_bonded_sites(
                &mut world.particles,
                &mut world.bonds,
                &sites,
                radius,
                layers,
                ice.density,
                0.0,
                Vec3::new(ice.edge_x, -ice_width / 2.0, bottom),
                0,
            );
            let far = ice.edge_x + ice.length - ice.clamp_width;
            let side = ice_width / 2.0 - ice.clamp_width;
            for i in 0..world.particles.len() {
                let p = world.particles.positions[i];
                if ice.clamp_width > 0.0 && (p.x > far || p.y.abs() > side) {
                    world.particles.kinds[i] = ParticleKind::Clamped;
                }
            }
        }
        IceKind::Broken => {
            let f = ice.field.as_ref().expect("validated");
            let field = generate_field(&FieldRequest {
                region: [ice.edge_x, ice.edge_x + ice.length, -ice_width / 2.0, ice_width / 2.0],
                side_min: f.floe_min,
                side_max: f.floe_max,
                concentration: f.concentration,
                gap: 0.5 * radius,
                seed: c.seed,
            });
            if (field.concentration - f.concentration).abs() > 0.01 {
                return Err(CaseError::new(
                    &lc.path,
                    "ice.field.concentration",
                    format!(
                        "the packing of this field reached {:.3}, not the {:.3} asked for (±0.01): square floes of \
                         {:.2}–{:.2} m in a {:.2} m × {:.2} m field pack to 0.80 at most; lower the concentration, \
                         widen the floe-size range or enlarge the field",
                        field.concentration, f.concentration, f.floe_min, f.floe_max, ice.length, ice_width
                    ),
                )
                .into());
            }
            for (k, floe) in field.floes.iter().enumerate() {
                let sites = hcp_block(floe.side, floe.side, radius, layers);
                let (s, co) = floe.angle.sin_cos();
                let h = floe.side / 2.0;
                // Local block origin is its corner: rotate the corner offset about the centre.
                let corner = Vec3::new(floe.x - (co * h - s * h), floe.y - (s * h + co * h), bottom);
                add_bonded_sites(
                    &mut world.particles,
                    &mut world.bonds,
                    &sites,
                    radius,
                    layers,
                    ice.density,
                    floe.angle,
                    corner,
                    k as u32 + 1,
                );
            }
            n_floes = field.floes.len();
            concentration = Some(field.concentration);
        }
    }
    if world.particles.is_empty() {
        return Err(CaseError::new(&lc.path, "ice", "the ice has no elements: it is smaller than one element").into());
    }

    // Structure.
    let s = &c.structure;
    let mesh = structure_mesh(lc, &mut warnings)?;
    let (lo, hi) = mesh.bounds();
    let start = Vec3::new(s.start_x, s.y, 0.0);
    let motion = Motion::Tow { velocity: Vec3::new(s.speed, 0.0, 0.0), start: c.run.settle, ramp: s.ramp };
    let mut structure = Structure::new(format!("{:?}", s.kind).to_lowercase(), mesh, start, motion, s.friction);
    if s.panels {
        structure.panel_forces = Some(vec![0.0; structure.mesh.triangles.len()]);
    }
    world.structures.push(structure);
    // The front of the structure within the ice's depth (a raked stem may overhang above it).
    let band = (bottom - radius, bottom + thickness + radius);
    let (front, widest) = section_in_band(&world.structures[0].mesh, band).unwrap_or((hi.x, hi.x));

    // Time step.
    let dt_critical = world.critical_time_step();
    let dt = match &c.run.dt {
        TimeStep::Seconds(v) => {
            if *v > dt_critical && !force {
                return Err(CaseError::new(
                    &lc.path,
                    "run.dt",
                    format!(
                        "{v:e} s is above the critical time step {dt_critical:.3e} s of this ice (E_p = {:e} Pa, R = {radius:.4} m): \
                         lower it, use \"auto\" ({:.3e} s), or pass --force to run anyway",
                        bond_parameters.modulus,
                        c.run.dt_factor * dt_critical
                    ),
                )
                .into());
            }
            *v
        }
        TimeStep::Word(_) => c.run.dt_factor * dt_critical,
    };
    world.params.dt = dt;
    let steps = ((c.run.settle + c.run.duration) / dt).ceil() as u64;

    // Characteristic length and clamp distances (SPEC §2.8).
    let e_ice = ice.measured.modulus.or(m.calibrate.and_then(|t| t.elastic_modulus)).unwrap_or(bond_parameters.modulus);
    let lc_m =
        (e_ice * thickness.powi(3) / (12.0 * (1.0 - m.poisson * m.poisson) * tank.water_density * GRAVITY)).powf(0.25);
    let mut clamp_distances = Vec::new();
    if ice.kind == IceKind::Level && ice.clamp_width > 0.0 {
        let side = ice_width / 2.0 - ice.clamp_width;
        clamp_distances.push(("left side".to_string(), side - (s.y + hi.y)));
        clamp_distances.push(("right side".to_string(), (s.y + lo.y) + side));
        let end = start.x + front + s.speed * c.run.duration;
        clamp_distances.push(("far end".to_string(), ice.edge_x + ice.length - ice.clamp_width - end));
        for (name, d) in &clamp_distances {
            if *d < 3.0 * lc_m {
                warnings.push(format!(
                    "the {name} clamp is {d:.3} m from the structure's path, less than 3 l_c = {:.3} m \
                     (l_c = {lc_m:.3} m with E = {e_ice:e} Pa): the clamp may stiffen the ice near the structure",
                    3.0 * lc_m
                ));
            }
        }
    }
    // First contact: the structure's front at the ice's depth reaches the ice edge. Fully
    // engaged: its widest section there has reached it too (SPEC §2.10); the statistics start
    // then, never before the first contact.
    // First contact, layer by layer: the structure's front within a layer's elements (their
    // centre ± R) reaches the foremost element of that layer (the layers of a sheet are
    // offset in x, and a raked stem meets the top layer first). The widest section is taken
    // over the ice's own depth.
    let widest = section_in_band(&world.structures[0].mesh, (bottom, bottom + thickness)).map_or(widest, |s| s.1);
    let mut layer_fronts: Vec<(f64, f64)> = Vec::new();
    for (x, r) in world.particles.positions.iter().zip(&world.particles.radii) {
        match layer_fronts.iter_mut().find(|(z, _)| (z - x.z).abs() < 0.5 * r) {
            Some(l) => l.1 = l.1.min(x.x - r),
            None => layer_fronts.push((x.z, x.x - r)),
        }
    }
    // (layer height, the structure's front there, the foremost element's face there)
    let nearest = layer_fronts
        .iter()
        .filter_map(|&(z, x_ice)| {
            let f = section_in_band(&world.structures[0].mesh, (z - radius, z + radius))?.0;
            Some((z, start.x + f, x_ice))
        })
        .min_by(|a, b| (a.2 - a.1).total_cmp(&(b.2 - b.1)));
    let gap = nearest.map_or(ice.edge_x - (start.x + front), |(_, f, x_ice)| x_ice - f);
    if let Some((z, f, x_ice)) = nearest.filter(|_| gap < 0.0) {
        warnings.push(format!(
            "the structure starts inside the ice: in the layer at z = {z:.4} m its front (x = {f:.4} m) lies \
             {:.1} mm beyond the face of the foremost element (x = {x_ice:.4} m); move structure.start_x back",
            -1e3 * gap
        ));
    }
    let tow_time = |distance: f64| time_to_travel(distance, s.speed, s.ramp);
    let first_contact = tow_time(gap);
    let fully_in_ice = tow_time(ice.edge_x - (start.x + widest)).max(first_contact);
    // As the run chooses it (`report::choose_window`), with the geometric first contact.
    let window = match c.run.given_window() {
        Some(w) => {
            if w[0] < first_contact {
                warnings.push(format!(
                    "run.window starts at {:.3} s, before the structure meets the ice at {first_contact:.3} s \
                     (geometric estimate): its statistics would take in load-free samples; start it at the first \
                     contact or later, or give \"contact\" to start it at the first contact plus the time to engage",
                    w[0]
                ));
            }
            w
        }
        None if fully_in_ice < c.run.duration => [fully_in_ice, c.run.duration],
        None if first_contact < c.run.duration => {
            warnings.push(format!(
                "the structure is not fully engaged before the run ends (at {fully_in_ice:.3} s of {:.3} s): the \
                 statistics start at the first contact",
                c.run.duration
            ));
            [first_contact, c.run.duration]
        }
        None => {
            let when =
                if first_contact.is_finite() { format!("at {first_contact:.3} s of") } else { "never, in".into() };
            warnings.push(format!(
                "the structure does not reach the ice before the run ends ({when} {:.3} s): the statistics use the \
                 second half of the tow",
                c.run.duration
            ));
            [0.5 * c.run.duration, c.run.duration]
        }
    };
    let snapshot_times = (1..=c.run.snapshots).map(|k| c.run.duration * k as f64 / c.run.snapshots as f64).collect();
    let n = world.particles.len();
    let nb = world.bonds.len();
    let info = BuildInfo {
        radius_m: radius,
        layers,
        thickness_m: thickness,
        n_particles: n,
        n_bonds: nb,
        n_floes,
        ice_concentration: concentration,
        dt_s: dt,
        dt_critical_s: dt_critical,
        steps,
        characteristic_length_m: lc_m,
        characteristic_modulus_pa: e_ice,
        clamp_distances_m: clamp_distances,
        fully_in_ice_s: fully_in_ice,
        window_s: window,
        first_contact_s: first_contact.is_finite().then_some(first_contact),
        engage_s: if fully_in_ice.is_finite() && first_contact.is_finite() {
            fully_in_ice - first_contact
        } else {
            0.0
        },
        memory_bytes: (n as u64) * 330 + (nb as u64) * 130,
        element_modulus_pa: bond_parameters.modulus,
        bond_normal_strength_pa: bond_parameters.normal_strength,
        bond_shear_strength_pa: bond_parameters.shear_strength,
        calibration: resolved.calibration.map(|(record, cache_file, from_cache)| CalibrationInfo {
            record,
            cache_file,
            from_cache,
        }),
        warnings,
    };
    let plan = RunPlan {
        settle: c.run.settle,
        duration: c.run.duration,
        sample_interval: 1.0 / c.run.sample_rate,
        frame_interval: c.run.frame_interval,
        snapshot_times,
        window,
        window_given: c.run.given_window().is_some(),
        engage: info.engage_s,
        first_contact: info.first_contact_s,
        ice_concentration: info.ice_concentration,
    };
    Ok(Built { world, info, plan })
}

fn structure_mesh(lc: &LoadedCase, warnings: &mut Vec<String>) -> Result<TriMesh, IoError> {
    let s = &lc.case.structure;
    Ok(match s.kind {
        StructureKind::Cylinder => {
            let g = s.cylinder.as_ref().expect("validated");
            shapes::cylinder(g.diameter, g.bottom, g.bottom + g.height, g.facets)
        }
        StructureKind::Plate => {
            let g = s.plate.as_ref().expect("validated");
            shapes::inclined_plate(g.width, g.length, g.thickness, g.angle, g.submerged)
        }
        StructureKind::WassBow => {
            let g = s.wass_bow.as_ref().expect("validated");
            shapes::WassBow {
                length: g.length,
                breadth_front: g.breadth_front,
                breadth_back: g.breadth_back,
                depth: g.depth,
                draft: g.draft,
                stem_angle: g.stem_angle,
                waterline_angle: g.waterline_angle,
                drift_angle: g.drift_angle,
            }
            .mesh()
        }
        StructureKind::Box => {
            let g = s.cuboid.as_ref().expect("validated");
            shapes::cuboid(Vec3::new(0.0, 0.0, g.centre_z), Vec3::new(g.length, g.width, g.height) * 0.5)
        }
        StructureKind::Mesh => {
            let g = s.mesh.as_ref().expect("validated");
            let path = lc.base_dir().join(&g.file);
            let loaded =
                crate::mesh_files::load_mesh(&path, g.scale, Vec3::from_array(g.offset), "structure.mesh.file")?;
            warnings.extend(loaded.warnings);
            loaded.mesh
        }
    })
}

/// Tow time at which a structure towed at `speed` after a raised-cosine ramp of `ramp`
/// seconds has travelled `distance` (0 for a distance ≤ 0, infinite when it never moves).
pub fn time_to_travel(distance: f64, speed: f64, ramp: f64) -> f64 {
    if distance <= 0.0 {
        return 0.0;
    }
    if speed <= 0.0 {
        return f64::INFINITY;
    }
    // During the ramp x(t) = v (t/2 − T/(2π) sin(π t/T)); after it x = v (t − T/2).
    if ramp <= 0.0 || distance >= 0.5 * speed * ramp {
        return distance / speed + 0.5 * ramp;
    }
    let x = |t: f64| speed * (0.5 * t - ramp / (2.0 * std::f64::consts::PI) * (std::f64::consts::PI * t / ramp).sin());
    let (mut lo, mut hi) = (0.0, ramp);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if x(mid) < distance { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The section of the mesh between heights band.0 and band.1 (body frame): its front (largest
/// x) and the x of its widest part (the foremost point of largest |y|), from the vertices
/// inside the band and the points where edges cross its planes.
fn section_in_band(mesh: &TriMesh, band: (f64, f64)) -> Option<(f64, f64)> {
    let mut points: Vec<Vec3> = Vec::new();
    for t in &mesh.triangles {
        let (a, b, c) = mesh.corners(t);
        for (p, q) in [(a, b), (b, c), (c, a)] {
            points.extend([p, q].into_iter().filter(|v| v.z >= band.0 && v.z <= band.1));
            for z in [band.0, band.1] {
                if (p.z - z) * (q.z - z) < 0.0 {
                    points.push(p + (q - p) * ((z - p.z) / (q.z - p.z)));
                }
            }
        }
    }
    let front = points.iter().map(|p| p.x).reduce(f64::max)?;
    let y_max = points.iter().map(|p| p.y.abs()).fold(0.0, f64::max);
    let widest = points.iter().filter(|p| p.y.abs() >= 0.99 * y_max).map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
    Some((front, widest))
}

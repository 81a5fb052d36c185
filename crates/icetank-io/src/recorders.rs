//! Recorders: what a run writes while it runs (loads.csv, bond_breaks.csv, frames), each
//! able to cut its file back to a checkpoint and append from there.

use crate::error::IoError;
use icetank_core::bonds::BondBreak;
use icetank_core::energy::EnergyState;
use icetank_core::stepper::LoadSums;
use icetank_core::{MotionExtremes, Vec3, World};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub const LOADS_HEADER: &str = "time_s,fx_n,fy_n,fz_n,mx_nm,my_nm,mz_nm,contacts,broken_bonds";
pub const BREAKS_HEADER: &str = "time_s,element_a,element_b,x_m,y_m,z_m,mode,normal_stress_pa,shear_stress_pa";

/// Sums the per-step loads of one sample interval (samples are averages, not decimations).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadAccumulator {
    pub force: Vec3,
    pub moment: Vec3,
    pub contacts: f64,
    pub steps: u64,
    /// Index of the sample being filled (sample k ends at (k+1)·interval).
    pub sample: u64,
}

/// Flushes a recorder's file to the disk.
fn flush_synced(file: &mut BufWriter<File>, path: &Path) -> Result<(), IoError> {
    file.flush().map_err(|e| IoError::file(path, e))?;
    file.get_ref().sync_data().map_err(|e| IoError::file(path, e))
}

/// Opens a CSV for appending after cutting it back to its header and `rows` data rows.
fn open_truncated(path: &Path, header: &str, rows: u64) -> Result<BufWriter<File>, IoError> {
    let err = |e| IoError::file(path, e);
    if rows == 0 || !path.exists() {
        let mut f = BufWriter::new(File::create(path).map_err(err)?);
        writeln!(f, "{header}").map_err(err)?;
        return Ok(f);
    }
    let mut keep: u64 = 0;
    {
        let f = File::open(path).map_err(err)?;
        let mut r = BufReader::new(f);
        let mut line = String::new();
        for _ in 0..=rows {
            line.clear();
            let n = r.read_line(&mut line).map_err(err)?;
            if n == 0 || !line.ends_with('\n') {
                return Err(IoError::Other(format!(
                    "{} holds fewer rows than the checkpoint expects ({rows}); it was changed or lost",
                    path.display()
                )));
            }
            keep += n as u64;
        }
    }
    let mut f = OpenOptions::new().write(true).open(path).map_err(err)?;
    f.set_len(keep).map_err(err)?;
    f.seek(SeekFrom::End(0)).map_err(err)?;
    Ok(BufWriter::new(f))
}

/// loads.csv: force (N) and moment about the reference point (N·m) that the ice exerts on the
/// structure, averaged over each sample interval, with the contact count (average) and the
/// broken-bond count (cumulative). Time is tow time, s.
pub struct LoadRecorder {
    file: BufWriter<File>,
    path: PathBuf,
    interval: f64,
    pub acc: LoadAccumulator,
    pub rows: u64,
}

impl LoadRecorder {
    pub fn open(path: &Path, interval: f64, rows: u64, acc: LoadAccumulator) -> Result<Self, IoError> {
        Ok(LoadRecorder { file: open_truncated(path, LOADS_HEADER, rows)?, path: path.into(), interval, acc, rows })
    }

    /// The sums of the sample being filled, for a stepper to add its steps' loads to.
    pub fn sums(&self) -> LoadSums {
        LoadSums { force: self.acc.force, moment: self.acc.moment, contacts: self.acc.contacts }
    }

    /// Takes back the sums after `steps` more steps were added to them.
    pub fn add_steps(&mut self, sums: LoadSums, steps: u64) {
        (self.acc.force, self.acc.moment, self.acc.contacts) = (sums.force, sums.moment, sums.contacts);
        self.acc.steps += steps;
    }

    /// Whether the sample being filled ends at tow time `t`.
    pub fn sample_ends(&self, t: f64) -> bool {
        t >= (self.acc.sample + 1) as f64 * self.interval - 1e-9 * self.interval
    }

    /// Writes the sample's row once the step that ended at tow time `t` closes it; true when
    /// it did. A world without a structure has no loads.
    pub fn close_sample(&mut self, t: f64, world: &World) -> Result<bool, IoError> {
        if world.structures.is_empty() || !self.sample_ends(t) {
            return Ok(false);
        }
        let a = &mut self.acc;
        let end = (a.sample + 1) as f64 * self.interval;
        let k = 1.0 / a.steps as f64;
        let (f, m) = (a.force * k, a.moment * k);
        let row = format!(
            "{:.6},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.3},{}",
            end,
            f.x,
            f.y,
            f.z,
            m.x,
            m.y,
            m.z,
            a.contacts * k,
            world.broken
        );
        writeln!(self.file, "{row}").map_err(|e| IoError::file(&self.path, e))?;
        self.rows += 1;
        let next = ((t / self.interval).floor() as u64).max(a.sample + 1);
        *a = LoadAccumulator { sample: next, ..Default::default() };
        Ok(true)
    }

    pub fn flush(&mut self) -> Result<(), IoError> {
        flush_synced(&mut self.file, &self.path)
    }
}

pub const ENERGY_HEADER: &str = "time_s,work_j,dissipated_j,bond_damping_j,contact_damping_j,friction_j,drag_j,fracture_j,crushing_j,kinetic_j,elastic_j,potential_j,residual_j";

/// The budget's reference: the ledger and the state when the tow started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyReference {
    pub ledger: icetank_core::energy::EnergyLedger,
    pub state: EnergyState,
}

/// energy.csv: the energy budget of the ice since the tow started, J, one row per load
/// sample: work of the structures; what was dissipated, in all and by mechanism; kinetic and
/// elastic energy held (absolute); the change of potential energy (gravity and buoyancy); and
/// the residual work − (dissipated + Δkinetic + Δelastic + Δpotential). `held` is the energy the
/// elements hold now, as [`World::energy_state`] gives it (the run's stepper sums it:
/// [`icetank_core::stepper::Stepper::energy_state`]); the ledger is `world`'s.
pub struct EnergyRecorder {
    file: BufWriter<File>,
    path: PathBuf,
    pub rows: u64,
    pub reference: Option<EnergyReference>,
}

impl EnergyRecorder {
    pub fn open(path: &Path, rows: u64, reference: Option<EnergyReference>) -> Result<Self, IoError> {
        Ok(EnergyRecorder { file: open_truncated(path, ENERGY_HEADER, rows)?, path: path.into(), rows, reference })
    }

    /// Fixes the reference at the start of the tow (once).
    pub fn start(&mut self, world: &World, held: EnergyState) {
        if self.reference.is_none() {
            self.reference = Some(EnergyReference { ledger: world.energy, state: held });
        }
    }

    /// The budget from the start of the tow to now.
    pub fn balance(&self, world: &World, held: EnergyState) -> Option<icetank_core::energy::EnergyBalance> {
        let r = self.reference?;
        Some(icetank_core::energy::EnergyBalance::new(r.ledger, r.state, world.energy, held))
    }

    pub fn record(&mut self, t: f64, world: &World, held: EnergyState) -> Result<(), IoError> {
        let Some(b) = self.balance(world, held) else { return Ok(()) };
        let l = &b.ledger;
        writeln!(
            self.file,
            "{t:.6},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e}",
            l.work,
            l.dissipated(),
            l.bond_damping,
            l.contact_damping,
            l.friction,
            l.drag,
            l.fracture,
            l.crushing,
            b.end.kinetic,
            b.end.elastic,
            b.end.potential - b.start.potential,
            b.residual()
        )
        .map_err(|e| IoError::file(&self.path, e))?;
        self.rows += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), IoError> {
        flush_synced(&mut self.file, &self.path)
    }
}

/// The fastest free element and the highest one above the water over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Extremes {
    pub max_speed: Extreme,
    pub max_height: Extreme,
}

/// One extreme: the value, the tow time it was seen at (s) and the element's label.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Extreme {
    pub value: f64,
    pub time_s: f64,
    pub element: u32,
    /// Whether an element has been seen: the first sets the extreme, whatever its value (the
    /// highest element of a sheet whose centres all float below the water is below it). A
    /// checkpoint written before this field had seen one.
    #[serde(default = "seen_before")]
    pub seen: bool,
}

fn seen_before() -> bool {
    true
}

impl Extreme {
    fn observe(&mut self, (value, slot): (f64, usize), t: f64, labels: &[u32]) {
        if !self.seen || value > self.value {
            *self = Extreme { value, time_s: t, element: labels[slot], seen: true };
        }
    }
}

impl Extremes {
    /// Looks at every free element now (tow time `t`, water level `level`).
    /// Takes in the extremes of the state at tow time `t` (`seen`, from the run's stepper:
    /// [`icetank_core::stepper::Stepper::motion_extremes`]); `world` names the elements.
    pub fn observe(&mut self, world: &World, seen: MotionExtremes, t: f64) {
        let labels = &world.particles.labels;
        if let Some(fastest) = seen.fastest {
            self.max_speed.observe(fastest, t, labels);
        }
        if let Some(highest) = seen.highest {
            self.max_height.observe(highest, t, labels);
        }
    }
}

/// bond_breaks.csv: one row per failed bond (tow time, stable element ids, bond centre in m,
/// mode, σ_max and τ_max in Pa).
pub struct BreakRecorder {
    file: BufWriter<File>,
    path: PathBuf,
    pub rows: u64,
}

impl BreakRecorder {
    pub fn open(path: &Path, rows: u64) -> Result<Self, IoError> {
        Ok(BreakRecorder { file: open_truncated(path, BREAKS_HEADER, rows)?, path: path.into(), rows })
    }

    pub fn record(&mut self, settle: f64, breaks: &[BondBreak]) -> Result<(), IoError> {
        for b in breaks {
            writeln!(
                self.file,
                "{:.6},{},{},{:.6},{:.6},{:.6},{},{:.6e},{:.6e}",
                b.time - settle,
                b.labels.0,
                b.labels.1,
                b.position.x,
                b.position.y,
                b.position.z,
                b.mode.as_str(),
                b.normal_stress,
                b.shear_stress
            )
            .map_err(|e| IoError::file(&self.path, e))?;
            self.rows += 1;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), IoError> {
        flush_synced(&mut self.file, &self.path)
    }
}

/// Particle and structure frames for ParaView: frames/particles_NNNN.vtu (points with radius,
/// velocity, intact bond count, floe id, element id) and frames/structure_NNNN.vtu (the mesh
/// at that instant), listed in frames.pvd.
pub struct FrameRecorder {
    dir: PathBuf,
    pub times: Vec<f64>,
}

impl FrameRecorder {
    pub fn open(run_dir: &Path, times: Vec<f64>) -> Result<Self, IoError> {
        let dir = run_dir.join("frames");
        std::fs::create_dir_all(&dir).map_err(|e| IoError::file(&dir, e))?;
        // Frames past a checkpoint are dropped.
        let r = FrameRecorder { dir, times };
        if let Ok(entries) = std::fs::read_dir(&r.dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if let Some(k) =
                    name.strip_suffix(".vtu").and_then(|s| s.rsplit('_').next()).and_then(|s| s.parse::<usize>().ok())
                    && k >= r.times.len()
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        r.write_pvd(run_dir)?;
        Ok(r)
    }

    pub fn write(&mut self, run_dir: &Path, t: f64, world: &World) -> Result<(), IoError> {
        let k = self.times.len();
        write_particles_vtu(&self.dir.join(format!("particles_{k:04}.vtu")), world)?;
        write_structure_vtu(&self.dir.join(format!("structure_{k:04}.vtu")), world)?;
        self.times.push(t);
        self.write_pvd(run_dir)
    }

    fn write_pvd(&self, run_dir: &Path) -> Result<(), IoError> {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (k, t) in self.times.iter().enumerate() {
            s += &format!("    <DataSet timestep=\"{t}\" part=\"0\" file=\"frames/particles_{k:04}.vtu\"/>\n");
            s += &format!("    <DataSet timestep=\"{t}\" part=\"1\" file=\"frames/structure_{k:04}.vtu\"/>\n");
        }
        s += "  </Collection>\n</VTKFile>\n";
        let path = run_dir.join("frames.pvd");
        std::fs::write(&path, s).map_err(|e| IoError::file(&path, e))
    }
}

/// zlib level of the frames: 6, zlib's default (level 9 saves about 1 % more for twice the
/// time on frames of f64 positions and velocities).
const FRAME_COMPRESSION_LEVEL: u32 = 6;

/// Writes one piece as a binary VTU frame, its arrays zlib-compressed (`vtkZLibDataCompressor`,
/// which ParaView and VTK read).
fn export(path: &Path, piece: vtkio::model::UnstructuredGridPiece) -> Result<(), IoError> {
    use vtkio::model::*;
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(piece),
    };
    let cannot = |e: &dyn std::fmt::Debug| IoError::Other(format!("{}: cannot write the frame: {e:?}", path.display()));
    let xml = vtk.try_into_xml_format(vtkio::xml::Compressor::ZLib, FRAME_COMPRESSION_LEVEL).map_err(|e| cannot(&e))?;
    xml.export(path).map_err(|e| cannot(&e))
}

pub fn write_particles_vtu(path: &Path, world: &World) -> Result<(), IoError> {
    use icetank_core::particles::ParticleKind;
    use vtkio::model::*;
    let p = &world.particles;
    let intact_all = world.bonds.intact_per_particle(p.len());
    // Elements crushed away are no longer ice.
    let kept: Vec<usize> = (0..p.len()).filter(|&i| p.kinds[i] != ParticleKind::Crushed).collect();
    let n = kept.len();
    let points: Vec<f64> = kept.iter().flat_map(|&i| p.positions[i].to_array()).collect();
    let piece = UnstructuredGridPiece {
        points: IOBuffer::F64(points),
        cells: Cells {
            cell_verts: VertexNumbers::XML { connectivity: (0..n as u64).collect(), offsets: (1..=n as u64).collect() },
            types: vec![CellType::Vertex; n],
        },
        data: Attributes {
            point: vec![
                Attribute::scalars("radius", 1).with_data(IOBuffer::F64(kept.iter().map(|&i| p.radii[i]).collect())),
                Attribute::vectors("velocity")
                    .with_data(IOBuffer::F64(kept.iter().flat_map(|&i| p.velocities[i].to_array()).collect())),
                Attribute::scalars("intact_bonds", 1)
                    .with_data(IOBuffer::I32(kept.iter().map(|&i| intact_all[i] as i32).collect())),
                Attribute::scalars("floe", 1)
                    .with_data(IOBuffer::I32(kept.iter().map(|&i| p.floes[i] as i32).collect())),
                Attribute::scalars("element", 1)
                    .with_data(IOBuffer::I32(kept.iter().map(|&i| p.labels[i] as i32).collect())),
            ],
            cell: vec![],
        },
    };
    export(path, piece)
}

pub fn write_structure_vtu(path: &Path, world: &World) -> Result<(), IoError> {
    use vtkio::model::*;
    let mut points = Vec::new();
    let mut conn = Vec::new();
    let mut pressure: Vec<f64> = Vec::new();
    let with_panels = world.structures.iter().all(|s| s.panel_forces.is_some());
    for s in &world.structures {
        if let Some(p) = &s.panel_forces {
            for (t, f) in s.mesh.triangles.iter().zip(p) {
                let (a, b, c) = s.mesh.corners(t);
                pressure.push(f / (0.5 * (b - a).cross(c - a).length()).max(1e-30));
            }
        }
        let base = (points.len() / 3) as u64;
        points.extend(s.mesh.vertices.iter().flat_map(|v| (*v + s.position).to_array()));
        conn.extend(s.mesh.triangles.iter().flat_map(|t| t.map(|i| base + i as u64)));
    }
    let nt = conn.len() / 3;
    let piece = UnstructuredGridPiece {
        points: IOBuffer::F64(points),
        cells: Cells {
            cell_verts: VertexNumbers::XML { connectivity: conn, offsets: (1..=nt as u64).map(|k| 3 * k).collect() },
            types: vec![CellType::Triangle; nt],
        },
        data: if with_panels && !pressure.is_empty() {
            Attributes {
                point: vec![],
                cell: vec![Attribute::scalars("pressure_pa", 1).with_data(IOBuffer::F64(pressure))],
            }
        } else {
            Attributes::new()
        },
    };
    export(path, piece)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sheet whose centres all float below the water: its highest element is below it, the
    /// first one seen at the highest, not element 0 at 0 m; the extremes move only upwards.
    #[test]
    fn the_highest_element_of_a_sheet_below_the_water_is_below_it() {
        let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/cssrc/202.toml");
        let sets = ["ice.length=0.4".to_string(), "ice.width=0.4".to_string()];
        let lc = crate::case::load_case(&case, Some("smoke"), &sets).unwrap();
        let mut w = crate::build::build(&lc, false).unwrap().world;
        let level = w.water.expect("the tank has water").level;
        let top = w.particles.positions.iter().map(|p| p.z).fold(f64::MIN, f64::max);
        // Sink the sheet so that every centre is 1 mm below the water at most.
        let sink = top - level + 1e-3;
        w.particles.positions.iter_mut().for_each(|p| p.z -= sink);
        w.particles.labels.reverse();
        let mut extremes = Extremes::default();
        extremes.observe(&w, w.motion_extremes(), 0.5);
        let h = extremes.max_height;
        assert!((h.value + 1e-3).abs() < 1e-12, "the highest centre is 1 mm below the water: {} m", h.value);
        let highest = w.motion_extremes().highest.unwrap().1;
        assert_eq!((h.time_s, h.element), (0.5, w.particles.labels[highest]));
        assert!(h.element != 0, "the highest element is named by its label");
        w.particles.positions.iter_mut().for_each(|p| p.z -= 1.0);
        extremes.observe(&w, w.motion_extremes(), 0.6);
        assert_eq!(extremes.max_height, h, "a lower state leaves the extreme");
    }

    #[test]
    fn compressed_frames_read_back_equal_and_smaller() {
        let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/cssrc/202.toml");
        let sets = ["ice.length=0.4".to_string(), "ice.width=0.4".to_string()];
        let lc = crate::case::load_case(&case, Some("smoke"), &sets).unwrap();
        let mut built = crate::build::build(&lc, false).unwrap();
        built.world.run_steps(20).unwrap();
        let w = &built.world;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("particles.vtu");
        write_particles_vtu(&path, w).unwrap();
        let text = std::fs::read(&path).unwrap();
        let head = String::from_utf8_lossy(&text[..text.len().min(400)]).to_string();
        assert!(head.contains("vtkZLibDataCompressor"), "{head}");
        // Uncompressed, the arrays alone are 60 bytes per element (positions, radius and
        // velocity in f64, three i32), and 80 in base64.
        let n = w.particles.len();
        assert!((text.len() as f64) < 60.0 * n as f64, "{} bytes for {n} elements", text.len());
        let vtk = vtkio::Vtk::import(&path).unwrap();
        let vtkio::model::DataSet::UnstructuredGrid { pieces, .. } = vtk.data else { panic!("not a grid") };
        let piece = pieces[0].load_piece_data(None).unwrap();
        let points: Vec<f64> = piece.points.cast_into().unwrap();
        let want: Vec<f64> = w.particles.positions.iter().flat_map(|p| p.to_array()).collect();
        assert_eq!(points, want, "positions read back bit for bit");
        let velocity = piece
            .data
            .point
            .iter()
            .find_map(|a| match a {
                vtkio::model::Attribute::DataArray(d) if d.name == "velocity" => d.data.clone().cast_into::<f64>(),
                _ => None,
            })
            .unwrap();
        let want: Vec<f64> = w.particles.velocities.iter().flat_map(|v| v.to_array()).collect();
        assert_eq!(velocity, want);
    }
}

//! Checkpoints: the whole world and the recorders' positions, written atomically.

use crate::error::IoError;
use icetank_core::World;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// How often to checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Interval {
    /// Simulated seconds.
    Simulated(f64),
    /// Wall-clock seconds.
    WallClock(f64),
}

impl Interval {
    /// A number is simulated seconds; a string with a unit ("30s", "10min", "2h") is wall
    /// clock.
    pub fn parse(v: &toml::Value) -> Result<Interval, String> {
        match v {
            toml::Value::Float(f) if *f > 0.0 => Ok(Interval::Simulated(*f)),
            toml::Value::Integer(i) if *i > 0 => Ok(Interval::Simulated(*i as f64)),
            toml::Value::String(s) => Interval::parse_str(s),
            other => {
                Err(format!("{other} is not valid: give simulated seconds (0.5) or wall clock (\"30s\", \"10min\")"))
            }
        }
    }

    /// The case-file form that [`Interval::parse`] reads back.
    pub fn to_toml(self) -> toml::Value {
        match self {
            Interval::Simulated(s) => toml::Value::Float(s),
            Interval::WallClock(s) => toml::Value::String(format!("{s}s")),
        }
    }

    pub fn parse_str(s: &str) -> Result<Interval, String> {
        let s = s.trim();
        let bad =
            || format!("`{s}` is not valid: give simulated seconds (0.5) or wall clock (\"30s\", \"10min\", \"1h\")");
        if let Ok(v) = s.parse::<f64>() {
            return if v > 0.0 { Ok(Interval::Simulated(v)) } else { Err(bad()) };
        }
        let (num, factor) = if let Some(n) = s.strip_suffix("min") {
            (n, 60.0)
        } else if let Some(n) = s.strip_suffix('h') {
            (n, 3600.0)
        } else if let Some(n) = s.strip_suffix('s') {
            (n, 1.0)
        } else {
            return Err(bad());
        };
        match num.trim().parse::<f64>() {
            Ok(v) if v > 0.0 => Ok(Interval::WallClock(v * factor)),
            _ => Err(bad()),
        }
    }
}

/// Where each recorder stands at a checkpoint, so a resume can cut its files back to it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecorderState {
    /// Data rows of loads.csv written.
    pub load_rows: u64,
    /// The partly filled sample.
    pub load_accumulator: crate::recorders::LoadAccumulator,
    pub break_rows: u64,
    pub frames_written: u64,
    pub snapshots_written: u64,
    /// Wall time of the run before this checkpoint, s.
    pub wall_s: f64,
    pub energy_rows: u64,
    pub energy_reference: Option<crate::recorders::EnergyReference>,
    pub extremes: crate::recorders::Extremes,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    pub world: World,
    pub recorders: RecorderState,
}

/// The checkpoint format this build writes and reads. A checkpoint starts with [`MAGIC`], the
/// format as a little-endian u32 and the version of icetank that wrote it (u16 length, UTF-8),
/// then the bincode of [`Checkpoint`]. Raise it whenever the world or the recorders change
/// shape.
pub const CHECKPOINT_FORMAT: u32 = 4;
/// The first bytes of every checkpoint since format 2 (format 1 had no header).
pub const MAGIC: &[u8; 8] = b"ICETANKC";

fn header() -> Vec<u8> {
    let writer = env!("CARGO_PKG_VERSION").as_bytes();
    let mut h = MAGIC.to_vec();
    h.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
    h.extend_from_slice(&(writer.len() as u16).to_le_bytes());
    h.extend_from_slice(writer);
    h
}

/// Splits a checkpoint file into its payload, or says which icetank wrote it and why this one
/// cannot read it.
fn payload<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a [u8], IoError> {
    let this = env!("CARGO_PKG_VERSION");
    let refuse = |written: String| {
        IoError::Case(crate::error::CaseError::new(
            path,
            "-",
            format!(
                "this checkpoint was written by {written}; icetank {this} reads checkpoint format \
                 {CHECKPOINT_FORMAT} only. Resume it with the icetank that wrote it, or run the case again \
                 (its case.toml is in the run directory)"
            ),
        ))
    };
    if bytes.len() < 14 || &bytes[..8] != MAGIC {
        return Err(refuse("an icetank older than 0.2.0 (checkpoint format 1, no version header)".into()));
    }
    let format = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    let len = u16::from_le_bytes(bytes[12..14].try_into().expect("2 bytes")) as usize;
    let writer = bytes.get(14..14 + len).map(|w| String::from_utf8_lossy(w).to_string()).unwrap_or_default();
    if format != CHECKPOINT_FORMAT {
        return Err(refuse(format!("icetank {writer} (checkpoint format {format})")));
    }
    Ok(&bytes[14 + len..])
}

pub fn checkpoint_paths(dir: &Path) -> [PathBuf; 2] {
    [dir.join("checkpoint.bin"), dir.join("checkpoint.prev.bin")]
}

/// Writes a checkpoint atomically (temp file, fsync, rename), keeping the previous one.
pub fn write_checkpoint(dir: &Path, cp: &Checkpoint) -> Result<(), IoError> {
    let [latest, previous] = checkpoint_paths(dir);
    let tmp = dir.join("checkpoint.tmp");
    let mut bytes = header();
    bincode::serialize_into(&mut bytes, cp)
        .map_err(|e| IoError::Other(format!("cannot encode the checkpoint: {e}")))?;
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(&bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        // A full disk leaves a partial temp file: remove it; the last checkpoints stay as they were.
        let _ = std::fs::remove_file(&tmp);
        return Err(IoError::file(&tmp, e));
    }
    if latest.exists() {
        std::fs::rename(&latest, &previous).map_err(|e| IoError::file(&previous, e))?;
    }
    std::fs::rename(&tmp, &latest).map_err(|e| IoError::file(&latest, e))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads the latest readable checkpoint (falling back to the previous one).
pub fn read_checkpoint(dir: &Path) -> Result<Checkpoint, IoError> {
    let mut last_err = None;
    for p in checkpoint_paths(dir) {
        match std::fs::read(&p) {
            Ok(bytes) => match bincode::deserialize::<Checkpoint>(payload(&p, &bytes)?) {
                Ok(cp) => return Ok(cp),
                Err(e) => last_err = Some(format!("{}: unreadable checkpoint ({e})", p.display())),
            },
            Err(e) => last_err = Some(format!("{}: {e}", p.display())),
        }
    }
    Err(IoError::Other(format!(
        "no checkpoint to resume from in {} ({}); runs write one every few minutes of wall time or as set by \
         --checkpoint-every",
        dir.display(),
        last_err.unwrap_or_default()
    )))
}

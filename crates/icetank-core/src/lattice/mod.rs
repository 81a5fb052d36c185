//! Hexagonal close packed ice (SPEC §2.2): sheets, blocks and their bond networks.

pub mod floes;

use crate::bonds::Bonds;
use crate::math::{Real, Vec3};
use crate::neighbour::pairs_within;
use crate::particles::{ParticleKind, ParticleSpec, Particles};
use serde::{Deserialize, Serialize};

/// √(2/3): HCP layer spacing over sphere diameter.
pub const LAYER_RATIO: Real = 0.816_496_580_927_726;

/// Element radius that gives `layers` layers in thickness h: R = h / (2 + 2(n−1)√(2/3)).
pub fn radius_for_layers(thickness: Real, layers: u32) -> Real {
    thickness / (2.0 + 2.0 * (layers as Real - 1.0) * LAYER_RATIO)
}

/// Thickness of `layers` layers of spheres of radius R.
pub fn thickness_of(radius: Real, layers: u32) -> Real {
    2.0 * radius * (1.0 + (layers as Real - 1.0) * LAYER_RATIO)
}

/// Number of layers closest to thickness h for radius R (at least 1).
pub fn layers_for_radius(thickness: Real, radius: Real) -> u32 {
    let n = ((thickness / (2.0 * radius) - 1.0) / LAYER_RATIO).round() + 1.0;
    n.max(1.0) as u32
}

/// Volume each element of a sheet stands for (choice, SPEC §2.1): the sheet's volume shared
/// equally, in-plane cell area 2√3 R² times h / n. Mass and buoyancy use it, so the sheet has
/// the ice's bulk density over its reported thickness whatever the porosity of the packing.
pub fn element_volume(radius: Real, layers: u32) -> Real {
    2.0 * 3f64.sqrt() * radius * radius * thickness_of(radius, layers) / layers as Real
}

/// Site k of row j in layer l of the HCP lattice (corner of the bottom layer's first sphere
/// touching x = 0, y = 0, z = 0).
#[inline]
fn site(i: usize, j: usize, l: usize, r: Real) -> Vec3 {
    let s3 = 3f64.sqrt();
    let b = (l % 2) as Real;
    Vec3::new(
        r + 2.0 * r * i as Real + r * (j % 2) as Real + r * b,
        r + s3 * r * j as Real + b * r / s3,
        r + 2.0 * r * LAYER_RATIO * l as Real,
    )
}

/// HCP sites of a block `length` × `width` × `layers`, every sphere fully inside the
/// rectangle [0, length] × [0, width]; bottom of the block at z = 0.
pub fn hcp_block(length: Real, width: Real, radius: Real, layers: u32) -> Vec<Vec3> {
    let nx = (length / (2.0 * radius)).ceil() as usize + 1;
    let ny = (width / (3f64.sqrt() * radius)).ceil() as usize + 1;
    let mut out = Vec::new();
    let eps = 1e-9 * radius;
    for l in 0..layers as usize {
        for j in 0..ny {
            for i in 0..nx {
                let p = site(i, j, l, radius);
                if p.x + radius <= length + eps && p.y + radius <= width + eps {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// HCP sites of nx × ny rectangular cells (2R × 2√3R, two sites per layer): exactly
/// 2·nx·ny·layers sites (the benchmark's standard problem).
pub fn hcp_cells(nx: usize, ny: usize, radius: Real, layers: u32) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(2 * nx * ny * layers as usize);
    for l in 0..layers as usize {
        for j in 0..2 * ny {
            for i in 0..nx {
                out.push(site(i, j, l, radius));
            }
        }
    }
    out
}

/// What a built sheet or block is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SheetReport {
    pub radius: Real,
    pub layers: u32,
    /// Real thickness of the lattice, m.
    pub thickness: Real,
    pub n_particles: usize,
    pub n_bonds: usize,
    /// First slot of the new particles.
    pub first: usize,
}

/// Adds bonded HCP sites (local coordinates) to the store, rotated by `angle` about z around
/// the local origin and then translated by `offset`. Every pair of new spheres whose gap is
/// at most 1e-6 R is bonded.
#[allow(clippy::too_many_arguments)]
pub fn add_bonded_sites(
    particles: &mut Particles,
    bonds: &mut Bonds,
    sites: &[Vec3],
    radius: Real,
    layers: u32,
    density: Real,
    angle: Real,
    offset: Vec3,
    floe: u32,
) -> SheetReport {
    let (s, c) = angle.sin_cos();
    let world: Vec<Vec3> =
        sites.iter().map(|p| Vec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z) + offset).collect();
    let first = particles.len();
    let volume = element_volume(radius, layers);
    for &p in &world {
        particles.push(ParticleSpec { position: p, radius, volume, density, kind: ParticleKind::Free, floe });
    }
    let radii = vec![radius; world.len()];
    let pairs = pairs_within(&world, &radii, 1e-6 * radius);
    for &(i, j) in &pairs {
        let d = world[i as usize].distance(world[j as usize]);
        bonds.push((first + i as usize) as u32, (first + j as usize) as u32, d);
    }
    SheetReport {
        radius,
        layers,
        thickness: thickness_of(radius, layers),
        n_particles: world.len(),
        n_bonds: pairs.len(),
        first,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bulk_elements_have_twelve_bonds() {
        let mut p = Particles::default();
        let mut b = Bonds::default();
        let r = 0.01;
        let sites = hcp_cells(6, 4, r, 5);
        let rep = add_bonded_sites(&mut p, &mut b, &sites, r, 5, 900.0, 0.0, Vec3::ZERO, 0);
        assert_eq!(rep.n_particles, 2 * 6 * 4 * 5);
        let count = b.intact_per_particle(p.len());
        assert_eq!(*count.iter().max().unwrap(), 12);
        // Every bond joins touching spheres.
        for k in 0..b.len() {
            assert!((b.rest_lengths[k] - 2.0 * r).abs() < 1e-12);
        }
        // The middle layer's interior element has 6 in-plane + 3 above + 3 below.
        assert!((thickness_of(r, 5) - rep.thickness).abs() < 1e-15);
    }

    #[test]
    fn radius_and_layers_round_trip() {
        let r = radius_for_layers(0.037, 5);
        assert!((thickness_of(r, 5) - 0.037).abs() < 1e-15);
        assert_eq!(layers_for_radius(0.037, r), 5);
    }

    #[test]
    fn sheet_mass_is_bulk_density_times_volume() {
        let r = 0.005;
        let n = 4;
        let (l, w) = (0.4, 0.3);
        let sites = hcp_block(l, w, r, n);
        let mut p = Particles::default();
        let mut b = Bonds::default();
        add_bonded_sites(&mut p, &mut b, &sites, r, n, 920.0, 0.0, Vec3::ZERO, 0);
        let mass: f64 = p.masses.iter().sum();
        let expect = 920.0 * l * w * thickness_of(r, n);
        // Edge rows lose part of a cell: within a few per cent of the rectangle.
        assert!((mass / expect - 1.0).abs() < 0.05, "{mass} vs {expect}");
        assert!(p.positions.iter().all(|q| q.x >= r - 1e-12 && q.x <= l - r + 1e-12));
    }
}

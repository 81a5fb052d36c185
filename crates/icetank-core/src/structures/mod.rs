//! Rigid structures: triangle meshes with prescribed motion, sphere–triangle contact
//! (SPEC §2.5, paper eqs. 4–10) and the six-component load.

pub mod mesh;
pub mod shapes;

use crate::contact::geometry::{TriangleFeature, closest_point_triangle};
use crate::contact::{ContactInput, ContactLaw};
use crate::math::{Real, Vec3};
use crate::neighbour::CellGrid;
use mesh::TriMesh;
use serde::{Deserialize, Serialize};

/// Prescribed motion of a structure (translation only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Motion {
    Fixed,
    /// Constant tow velocity from `start` (s), reached through a smooth (1 − cos) ramp of
    /// `ramp` seconds.
    Tow {
        velocity: Vec3,
        start: Real,
        ramp: Real,
    },
    /// Piecewise-linear velocity through (time, velocity) points, constant outside them.
    Schedule {
        points: Vec<(Real, Vec3)>,
    },
}

impl Motion {
    /// Position and velocity after the step from t to t + Δt that starts at `position`:
    /// the midpoint velocity moves it, the velocity at the step's end is its new velocity
    /// ([`Structure::advance`]; a stepper that plans structure motion ahead uses it too).
    pub fn advanced(&self, position: Vec3, t: Real, dt: Real) -> (Vec3, Vec3) {
        (position + self.velocity(t + 0.5 * dt) * dt, self.velocity(t + dt))
    }

    /// Velocity at time t, m/s.
    pub fn velocity(&self, t: Real) -> Vec3 {
        match self {
            Motion::Fixed => Vec3::ZERO,
            Motion::Tow { velocity, start, ramp } => {
                if t <= *start {
                    Vec3::ZERO
                } else if t >= start + ramp {
                    *velocity
                } else {
                    let s = (t - start) / ramp;
                    *velocity * (0.5 - 0.5 * (std::f64::consts::PI * s).cos())
                }
            }
            Motion::Schedule { points } => {
                let Some(first) = points.first() else { return Vec3::ZERO };
                if t <= first.0 {
                    return first.1;
                }
                for w in points.windows(2) {
                    if t <= w[1].0 {
                        let s = (t - w[0].0) / (w[1].0 - w[0].0);
                        return w[0].1 + (w[1].1 - w[0].1) * s;
                    }
                }
                points.last().map(|p| p.1).unwrap_or(Vec3::ZERO)
            }
        }
    }
}

/// Force and moment the ice exerts on a structure, with the contact count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StructureLoad {
    /// N.
    pub force: Vec3,
    /// About the reference point, N·m.
    pub moment: Vec3,
    /// Spheres in contact.
    pub contacts: u32,
}

/// Triangles near each particle, found through the cell grid.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Candidates {
    /// Particles with at least one candidate triangle, ascending slots.
    pub active: Vec<u32>,
    /// Triangles of `active[k]`: `triangles[start[k]..start[k+1]]`.
    pub start: Vec<u32>,
    pub triangles: Vec<u32>,
    /// Tangential spring per active particle, N (one history per sphere and structure).
    pub springs: Vec<Vec3>,
    /// Crushed depth per active particle, m (physics.md "Crushing").
    pub crushed: Vec<Real>,
    /// Reference-point position at the last build.
    pub built_at: Option<Vec3>,
}

/// What a mesh does to one sphere this step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshForce {
    /// Force on the sphere, N.
    pub force: Vec3,
    /// Moment on the sphere about its centre, N·m.
    pub torque: Vec3,
    /// Moment of the sphere's reaction about the structure's reference point, N·m.
    pub moment_on_structure: Vec3,
    pub in_contact: bool,
    /// Panel (triangle) the contact is booked to and the normal force on it, N.
    pub panel: u32,
    pub normal_force: Real,
    /// Elastic energy held by the contact, J.
    pub stored: Real,
    /// Energy taken out by its dashpot, by sliding and by crushing over this step, J.
    pub damped: Real,
    pub slid: Real,
    pub crushing: Real,
}

/// A rigid structure.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Structure {
    pub name: String,
    /// Body-frame mesh: world vertex = `position` + vertex.
    pub mesh: TriMesh,
    /// Reference point, m.
    pub position: Vec3,
    pub velocity: Vec3,
    pub motion: Motion,
    /// Ice–structure friction μ_w.
    pub friction: Real,
    pub candidates: Candidates,
    pub outputs: Vec<MeshForce>,
    pub load: StructureLoad,
    /// Normal force the ice puts on each triangle in the last step (pressure panels: divide by
    /// the triangle area), N, when enabled. Each sphere's contact is booked to the triangle of
    /// its deepest feature.
    pub panel_forces: Option<Vec<Real>>,
}

/// One accepted feature contact of a sphere with a mesh.
#[derive(Clone, Copy, Debug)]
struct FeatureContact {
    overlap: Real,
    normal: Vec3,
    point: Vec3,
    triangle: u32,
    feature: TriangleFeature,
    /// Triangle, edge or vertex id of the feature.
    id: u32,
}

/// Most feature contacts one sphere can have with one mesh; more are ignored (a sphere would
/// have to touch more than 32 triangles at once).
const MAX_FEATURES: usize = 32;

/// Resolved contact of a sphere with a mesh: the elastic resultant of its feature contacts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshContact {
    /// Effective overlap |Σ δ_i n_i|, m.
    pub overlap: Real,
    /// Unit normal from the mesh to the sphere.
    pub normal: Vec3,
    /// Overlap-weighted contact point, body frame, m.
    pub point: Vec3,
    /// Feature contacts that took part (after de-duplication).
    pub features: u32,
    /// Triangle of the deepest accepted feature (the panel the load is booked to).
    pub triangle: u32,
}

/// Contact of a sphere (body-frame centre `p`, radius `r`) with candidate triangles of a mesh
/// (SPEC §2.5). Every triangle gives its closest point and feature; a feature contact counts
/// only where the distance to the mesh has a local minimum, so a sphere on a shared edge or
/// vertex, or on a finely faceted convex surface, gets exactly one contact:
/// - a face contact always counts (on a closed mesh with the signed distance along the face
///   normal, so a sphere that crossed the plane is pushed back out);
/// - an edge contact counts once, and only when every triangle sharing the edge reports that
///   edge (otherwise one of them holds a closer point);
/// - a vertex contact likewise, when every triangle around the vertex reports it;
/// - on a closed mesh, edges and vertices count only for a centre in front of the reporting
///   face (from inside the body their unsigned normal would point inwards).
///
/// Should rounding leave no feature accepted, the deepest one is used. Several accepted
/// contacts (a sphere in a concave corner) combine into one resultant, so one tangential
/// history serves the sphere as it moves across triangles.
pub fn contact_sphere_mesh(mesh: &TriMesh, triangles: &[u32], p: Vec3, r: Real) -> Option<MeshContact> {
    let dummy = FeatureContact {
        overlap: 0.0,
        normal: Vec3::ZERO,
        point: Vec3::ZERO,
        triangle: 0,
        feature: TriangleFeature::Face,
        id: 0,
    };
    let mut found = [dummy; MAX_FEATURES];
    let mut n = 0usize;
    for &t in triangles {
        let tri = &mesh.triangles[t as usize];
        let (a, b, c) = mesh.corners(tri);
        let (q, feature) = closest_point_triangle(p, a, b, c);
        let contact = match feature {
            TriangleFeature::Face => {
                let fn_ = mesh.normals[t as usize];
                let d = (p - a).dot(fn_);
                if mesh.closed {
                    (d < r && d > -r).then_some((r - d, fn_))
                } else {
                    (d.abs() < r).then(|| (r - d.abs(), if d >= 0.0 { fn_ } else { -fn_ }))
                }
            }
            _ => {
                // On a closed mesh an edge or vertex only touches a sphere whose centre is in
                // front of the reporting face: from behind it (inside the body) the unsigned
                // normal would point inwards and drive the sphere deeper; the signed face
                // contacts push such a sphere out.
                let v = p - q;
                let dist = v.length();
                let in_front = !mesh.closed || (p - a).dot(mesh.normals[t as usize]) > 0.0;
                (in_front && dist < r && dist > 0.0).then(|| (r - dist, v / dist))
            }
        };
        if let Some((overlap, normal)) = contact
            && n < MAX_FEATURES
        {
            let id = match feature {
                TriangleFeature::Face => t,
                TriangleFeature::Edge(k) => mesh.triangle_edges[t as usize][k as usize],
                TriangleFeature::Vertex(k) => tri[k as usize],
            };
            found[n] = FeatureContact { overlap, normal, point: q, triangle: t, feature, id };
            n += 1;
        }
    }
    if n == 0 {
        return None;
    }
    let found = &mut found[..n];
    // Group equal features together: faces first, then edges, then vertices, by id.
    let rank = |c: &FeatureContact| match c.feature {
        TriangleFeature::Face => 0u8,
        TriangleFeature::Edge(_) => 1,
        TriangleFeature::Vertex(_) => 2,
    };
    found.sort_unstable_by_key(|c| (rank(c), c.id, c.triangle));
    let mut sum = Vec3::ZERO;
    let mut point = Vec3::ZERO;
    let mut weight = 0.0;
    let mut count = 0u32;
    let (mut deepest_overlap, mut panel) = (0.0, 0u32);
    let mut k = 0;
    while k < n {
        let mut j = k + 1;
        while j < n && rank(&found[j]) == rank(&found[k]) && found[j].id == found[k].id {
            j += 1;
        }
        let c = &found[k];
        let reports = (j - k) as u32;
        let minimum = match c.feature {
            TriangleFeature::Face => true,
            TriangleFeature::Edge(_) => reports == mesh.edge_valence[c.id as usize] as u32,
            TriangleFeature::Vertex(_) => reports == mesh.vertex_valence[c.id as usize] as u32,
        };
        if minimum {
            if c.overlap > deepest_overlap {
                deepest_overlap = c.overlap;
                panel = c.triangle;
            }
            sum += c.normal * c.overlap;
            point += c.point * c.overlap;
            weight += c.overlap;
            count += 1;
        }
        k = j;
    }
    if count == 0 {
        let deepest = found.iter().fold(found[0], |a, c| if c.overlap > a.overlap { *c } else { a });
        return Some(MeshContact {
            overlap: deepest.overlap,
            normal: deepest.normal,
            point: deepest.point,
            features: 1,
            triangle: deepest.triangle,
        });
    }
    let overlap = sum.length();
    if overlap <= 0.0 || weight <= 0.0 {
        return None;
    }
    Some(MeshContact { overlap, normal: sum / overlap, point: point / weight, features: count, triangle: panel })
}

impl Structure {
    pub fn new(name: impl Into<String>, mesh: TriMesh, position: Vec3, motion: Motion, friction: Real) -> Self {
        Structure {
            name: name.into(),
            mesh,
            position,
            velocity: Vec3::ZERO,
            motion,
            friction,
            candidates: Candidates::default(),
            outputs: Vec::new(),
            load: StructureLoad::default(),
            panel_forces: None,
        }
    }

    /// Moves the reference point over one step (midpoint velocity).
    pub fn advance(&mut self, t: Real, dt: Real) {
        (self.position, self.velocity) = self.motion.advanced(self.position, t, dt);
    }

    /// True when the structure has moved more than half the skin since the candidates were
    /// found.
    pub fn needs_candidates(&self, skin: Real) -> bool {
        match self.candidates.built_at {
            None => true,
            Some(at) => at.distance(self.position) > 0.5 * skin,
        }
    }

    /// Finds every triangle within `r + margin` of each particle: the pairs (particle, triangle)
    /// whose particle lies in the triangle's box grown by `r_max + margin` and within
    /// `r + margin` of the triangle, in particle order, then triangle order. The grid binned
    /// the particles where they were at its build; `moved` bounds how far any has moved since
    /// (half the skin between rebuilds), so the grid is searched that much wider, and the pairs
    /// depend on the positions alone (the GPU's search, which has no grid, finds the same).
    /// Springs carry over by particle label.
    pub fn find_candidates(
        &mut self,
        grid: &CellGrid,
        positions: &[Vec3],
        radii: &[Real],
        labels: &[u32],
        margin: Real,
        moved: Real,
    ) {
        let r_max = radii.iter().cloned().fold(0.0, f64::max);
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (t, tri) in self.mesh.triangles.iter().enumerate() {
            let (a, b, c) = self.mesh.corners(tri);
            let (a, b, c) = (a + self.position, b + self.position, c + self.position);
            let reach = Vec3::splat(r_max + margin);
            let lo = a.min(b).min(c) - reach;
            let hi = a.max(b).max(c) + reach;
            let wider = Vec3::splat(moved);
            grid.for_each_in_box(lo - wider, hi + wider, |j| {
                let p = positions[j as usize];
                if p.cmpge(lo).all() && p.cmple(hi).all() {
                    let (q, _) = closest_point_triangle(p, a, b, c);
                    let reach = radii[j as usize] + margin;
                    if q.distance_squared(p) < reach * reach {
                        pairs.push((j, t as u32));
                    }
                }
            });
        }
        pairs.sort_unstable();
        let old = &self.candidates;
        let mut history: Vec<(u32, Vec3, Real)> = (0..old.active.len())
            .filter(|&k| old.springs[k] != Vec3::ZERO || old.crushed[k] != 0.0)
            .map(|k| (labels[old.active[k] as usize], old.springs[k], old.crushed[k]))
            .collect();
        history.sort_unstable_by_key(|h| h.0);
        let mut cand = Candidates { built_at: Some(self.position), ..Default::default() };
        cand.start.push(0);
        for (j, t) in pairs {
            if cand.active.last() != Some(&j) {
                if !cand.active.is_empty() {
                    cand.start.push(cand.triangles.len() as u32);
                }
                cand.active.push(j);
                let (spring, crushed) = match history.binary_search_by_key(&labels[j as usize], |h| h.0) {
                    Ok(k) => (history[k].1, history[k].2),
                    Err(_) => (Vec3::ZERO, 0.0),
                };
                cand.springs.push(spring);
                cand.crushed.push(crushed);
            }
            cand.triangles.push(t);
        }
        if !cand.active.is_empty() {
            cand.start.push(cand.triangles.len() as u32);
        }
        self.outputs.clear();
        self.outputs.resize(cand.active.len(), MeshForce::default());
        self.candidates = cand;
    }

    /// Translates the candidate list to a new particle order (`new_slot[old]`).
    pub fn remap(&mut self, new_slot: &[u32]) {
        for a in self.candidates.active.iter_mut() {
            *a = new_slot[*a as usize];
        }
        // Keep `active` ascending: rebuild forced.
        self.candidates.built_at = None;
    }
}

/// Inputs to the mesh-contact pass of one sphere.
#[derive(Clone, Copy, Debug)]
pub struct SphereState {
    pub position: Vec3,
    pub velocity: Vec3,
    pub spin: Vec3,
    pub radius: Real,
    pub mass: Real,
}

/// The sphere–mesh contact force (paper eqs. 6–9) for one sphere: returns the force record
/// and the new tangential spring.
pub fn mesh_force(
    structure: &Structure,
    triangles: &[u32],
    s: SphereState,
    (spring, crushed): (Vec3, Real),
    law: &ContactLaw,
    dt: Real,
) -> (MeshForce, (Vec3, Real)) {
    let local = s.position - structure.position;
    let Some(c) = contact_sphere_mesh(&structure.mesh, triangles, local, s.radius) else {
        // Apart, the pair forgets its crushed depth with its spring: another face meets next.
        return (MeshForce::default(), (Vec3::ZERO, 0.0));
    };
    let arm = c.point - local;
    let v_surface = s.velocity + s.spin.cross(arm);
    let out = law.force(ContactInput {
        overlap: c.overlap,
        normal: c.normal,
        relative_velocity: v_surface - structure.velocity,
        spring,
        effective_mass: s.mass,
        dt,
        crushed,
    });
    let record = MeshForce {
        force: out.force,
        torque: arm.cross(out.force),
        moment_on_structure: c.point.cross(-out.force),
        in_contact: true,
        panel: c.triangle,
        normal_force: out.normal_force,
        stored: law.stored_energy(c.overlap, out.crushed, out.spring),
        damped: out.damped,
        slid: out.slid,
        crushing: out.crushing,
    };
    (record, (out.spring, out.crushed))
}

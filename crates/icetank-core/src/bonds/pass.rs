//! One chunk of the bond pass: every intact bond of the chunk updated with [`BondLaw::update`]
//! (the scalar kernel) or eight bonds at a time in SIMD lanes (the AVX2 and AVX-512 kernels).
//!
//! The lanes repeat the reference's arithmetic operation for operation, in its order, and
//! fuse nothing: the three kernels give the same bits, which `tests` checks on a sheet that
//! breaks. A bond that fails in a block is handed to the reference, which logs it.

use super::lanes::{self, LANES, Lanes, V};
use super::{BondBreak, BondInput, BondLaw, BondOutput, BondState, StateBlock};
use crate::World;
use crate::kernel::Kernel;
use crate::math::{Real, Vec3};
use crate::particles::{ParticleKind, Particles};
use std::f64::consts::PI;

/// What a chunk gives back: its failures (bond index, event), the energy its dashpots took
/// and the energy its failures released, J.
pub type ChunkBreaks = (Vec<(usize, BondBreak)>, Real, Real);

/// What every bond of the pass shares.
#[derive(Clone, Copy)]
pub struct PassContext<'a> {
    pub law: &'a BondLaw,
    pub particles: &'a Particles,
    pub a: &'a [u32],
    pub b: &'a [u32],
    pub rest_lengths: &'a [Real],
    pub dt: Real,
    pub time: Real,
    pub crushing_strength: Real,
}

/// The bonds `first..first + outputs.len()` with the given kernel; `states` holds their blocks
/// (`first` is a multiple of the block size). The caller has checked that the processor runs
/// the kernel ([`crate::kernel::checked`]); one that does not falls back to the scalar kernel.
pub fn chunk(
    kernel: Kernel,
    cx: &PassContext,
    first: usize,
    states: &mut [StateBlock],
    outputs: &mut [BondOutput],
    intact: &mut [bool],
) -> ChunkBreaks {
    assert!(
        first.is_multiple_of(LANES) && states.len() == outputs.len().div_ceil(LANES) && intact.len() == outputs.len()
    );
    #[cfg(target_arch = "x86_64")]
    match kernel {
        // SAFETY: each arm runs only when the processor has the instructions it is compiled
        // for, which `is_available` asks the processor for (its answer is cached by std).
        Kernel::Avx512 if kernel.is_available() => return unsafe { chunk_avx512(cx, first, states, outputs, intact) },
        Kernel::Avx2 if kernel.is_available() => return unsafe { chunk_avx2(cx, first, states, outputs, intact) },
        _ => {}
    }
    let _ = kernel;
    chunk_scalar(cx, first, states, outputs, intact)
}

#[inline(always)]
fn input(cx: &PassContext, k: usize) -> BondInput {
    let p = cx.particles;
    let (i, j) = (cx.a[k] as usize, cx.b[k] as usize);
    let (mass, inertia) = World::pair_inertia(p, i, j);
    BondInput {
        pa: p.positions[i],
        pb: p.positions[j],
        va: p.velocities[i],
        vb: p.velocities[j],
        wa: p.angular_velocities[i],
        wb: p.angular_velocities[j],
        ra: p.radii[i],
        rb: p.radii[j],
        mass,
        inertia,
        rest_length: cx.rest_lengths[k],
        dt: cx.dt,
        crushing_strength: cx.crushing_strength,
    }
}

/// Updates bond k with the reference law; returns its damped energy, and its failure with the
/// energy released when it fails.
#[inline(always)]
fn reference(
    cx: &PassContext,
    k: usize,
    s: &mut BondState,
    out: &mut BondOutput,
    ok: &mut bool,
) -> (Real, Option<(BondBreak, Real)>) {
    let u = cx.law.update(*s, input(cx, k));
    *s = u.state;
    *out = u.output;
    let failure = u.failure.map(|(mode, sigma, tau)| {
        *ok = false;
        let p = cx.particles;
        let (i, j) = (cx.a[k] as usize, cx.b[k] as usize);
        let event = BondBreak {
            time: cx.time,
            labels: (p.labels[i], p.labels[j]),
            position: u.centre,
            mode,
            normal_stress: sigma,
            shear_stress: tau,
        };
        (event, u.released)
    });
    (u.damped, failure)
}

fn chunk_scalar(
    cx: &PassContext,
    first: usize,
    states: &mut [StateBlock],
    outputs: &mut [BondOutput],
    intact: &mut [bool],
) -> ChunkBreaks {
    let mut broke = Vec::new();
    let (mut damped, mut released) = (0.0, 0.0);
    for (o, (out, ok)) in outputs.iter_mut().zip(intact.iter_mut()).enumerate() {
        if !*ok {
            continue;
        }
        let block = &mut states[o / LANES];
        let mut s = block.get(o % LANES);
        let (d, failure) = reference(cx, first + o, &mut s, out, ok);
        block.set(o % LANES, s);
        damped += d;
        if let Some((event, r)) = failure {
            released += r;
            broke.push((first + o, event));
        }
    }
    (broke, damped, released)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl")]
unsafe fn chunk_avx512(
    cx: &PassContext,
    first: usize,
    states: &mut [StateBlock],
    outputs: &mut [BondOutput],
    intact: &mut [bool],
) -> ChunkBreaks {
    chunk_lanes::<lanes::x86::Zmm>(cx, first, states, outputs, intact)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn chunk_avx2(
    cx: &PassContext,
    first: usize,
    states: &mut [StateBlock],
    outputs: &mut [BondOutput],
    intact: &mut [bool],
) -> ChunkBreaks {
    chunk_lanes::<lanes::x86::Ymm2>(cx, first, states, outputs, intact)
}

/// The number of `Real`s in a `T` (its stride in a slice, counted in reals).
const fn reals_in<T>() -> usize {
    assert!(std::mem::size_of::<T>().is_multiple_of(std::mem::size_of::<Real>()));
    std::mem::size_of::<T>() / std::mem::size_of::<Real>()
}

/// The `Real` at `field` bytes into the records `of[at[l]]`, gathered.
///
/// # Safety
/// `at[l] < of.len()` for every lane, and `field` is the offset of a `Real` inside `T`.
#[inline(always)]
unsafe fn gather_field<R: Lanes, T>(of: &[T], field: usize, at: &[usize; LANES]) -> R {
    let offsets: [i64; LANES] = std::array::from_fn(|l| (at[l] * reals_in::<T>()) as i64);
    // SAFETY: every record at[l] is in `of`, and the field is a Real inside it.
    unsafe { R::gather((of.as_ptr() as *const u8).add(field) as *const Real, &offsets) }
}

/// The `Vec3` at `field` bytes into the records `of[at[l]]`, gathered.
///
/// # Safety
/// As [`gather_field`], for a `Vec3` field.
#[inline(always)]
unsafe fn gather_vectors<R: Lanes, T>(of: &[T], field: usize, at: &[usize; LANES]) -> V<R> {
    use std::mem::offset_of;
    // SAFETY: the caller's, for the three components of the vector.
    unsafe {
        V {
            x: gather_field(of, field + offset_of!(Vec3, x), at),
            y: gather_field(of, field + offset_of!(Vec3, y), at),
            z: gather_field(of, field + offset_of!(Vec3, z), at),
        }
    }
}

/// Writes the reals `v` at `field` bytes into the records `into[l]` of the lanes in `mask`.
///
/// # Safety
/// `into.len() >= LANES`, and `field` is the offset of a `Real` inside `T`.
#[inline(always)]
unsafe fn scatter_field<R: Lanes, T>(into: &mut [T], field: usize, mask: [bool; LANES], v: R) {
    let offsets: [i64; LANES] = std::array::from_fn(|l| (l * reals_in::<T>()) as i64);
    // SAFETY: the caller's.
    unsafe { v.scatter((into.as_mut_ptr() as *mut u8).add(field) as *mut Real, &offsets, mask) }
}

/// As [`scatter_field`], for a `Vec3` field.
///
/// # Safety
/// As [`scatter_field`].
#[inline(always)]
unsafe fn scatter_vectors<R: Lanes, T>(into: &mut [T], field: usize, mask: [bool; LANES], v: V<R>) {
    use std::mem::offset_of;
    // SAFETY: the caller's, for the three components.
    unsafe {
        scatter_field(into, field + offset_of!(Vec3, x), mask, v.x);
        scatter_field(into, field + offset_of!(Vec3, y), mask, v.y);
        scatter_field(into, field + offset_of!(Vec3, z), mask, v.z);
    }
}

/// The chunk in blocks of [`LANES`] bonds: gather each block's inputs into lanes, update all
/// lanes, write back the lanes that hold, and hand the failing ones to the reference, in bond
/// order (the sums follow bond order too, as in the scalar kernel).
///
/// Runs only inside a function compiled for `R`'s instruction set (the `Lanes` types).
#[inline(always)]
fn chunk_lanes<R: Lanes>(
    cx: &PassContext,
    first: usize,
    states: &mut [StateBlock],
    outputs: &mut [BondOutput],
    intact: &mut [bool],
) -> ChunkBreaks {
    use std::mem::offset_of;
    // The gathers read unchecked: every element slot the chunk names must exist.
    let n_particles = cx.particles.len();
    let range = first..first + outputs.len();
    assert!(
        cx.a[range.clone()].iter().chain(&cx.b[range]).all(|&i| (i as usize) < n_particles),
        "a bond names an element slot that does not exist"
    );
    let mut broke = Vec::new();
    let (mut damped, mut released) = (0.0, 0.0);
    let n = outputs.len();
    let mut base = 0;
    while base < n {
        let width = LANES.min(n - base);
        let live: [bool; LANES] = std::array::from_fn(|l| l < width && intact[base + l]);
        if !live.iter().any(|&x| x) {
            base += width;
            continue;
        }
        // SAFETY: the slots were checked above; lanes past the chunk's end repeat its last bond.
        let springs = &mut states[base / LANES];
        let block = unsafe { Block::<R>::gather(cx, first + base, width, springs) };
        let r = block.update(cx.law, cx.dt, cx.crushing_strength);
        let fails = R::mask_to_array(r.fails);
        let holds: [bool; LANES] = std::array::from_fn(|l| live[l] && !fails[l]);
        // The springs of the lanes that hold change; the others (broken, failing, past the
        // end) keep theirs.
        let keep = R::mask_from_array(holds);
        let store = |into: &mut [Real; LANES], new: R, old: R| *into = R::select(keep, new, old).to_array();
        let (shear, bend) = (r.shear_force.components(), r.bend_moment.components());
        let (old_shear, old_bend) = (block.shear_force.components(), block.bend_moment.components());
        for c in 0..3 {
            store(&mut springs.shear_force[c], shear[c], old_shear[c]);
            store(&mut springs.bend_moment[c], bend[c], old_bend[c]);
        }
        store(&mut springs.twist_moment, r.twist_moment, block.twist_moment);
        if width == LANES {
            let outputs = &mut outputs[base..];
            // SAFETY: eight records from `base` on, and the fields are where offset_of says.
            unsafe {
                scatter_vectors(outputs, offset_of!(BondOutput, force_on_a), holds, r.force_on_a);
                scatter_vectors(outputs, offset_of!(BondOutput, torque_on_a), holds, r.torque_on_a);
            }
        } else {
            let (force, torque) = (r.force_on_a.lanes(), r.torque_on_a.lanes());
            for l in (0..width).filter(|&l| holds[l]) {
                outputs[base + l] = BondOutput { force_on_a: force[l], torque_on_a: torque[l] };
            }
        }
        let lane_damped = r.damped.to_array();
        for l in (0..width).filter(|&l| live[l]) {
            let o = base + l;
            if fails[l] {
                let mut s = springs.get(l);
                let (d, failure) = reference(cx, first + o, &mut s, &mut outputs[o], &mut intact[o]);
                springs.set(l, s);
                damped += d;
                if let Some((event, e)) = failure {
                    released += e;
                    broke.push((first + o, event));
                }
            } else {
                damped += lane_damped[l];
            }
        }
        base += width;
    }
    (broke, damped, released)
}

/// The inputs of one block of bonds, lane l holding bond `first + l`.
struct Block<R: Lanes> {
    pa: V<R>,
    pb: V<R>,
    va: V<R>,
    vb: V<R>,
    wa: V<R>,
    wb: V<R>,
    ra: R,
    rb: R,
    mass: R,
    inertia: R,
    rest_length: R,
    shear_force: V<R>,
    bend_moment: V<R>,
    twist_moment: R,
}

/// What a block's update gives.
struct BlockUpdate<R: Lanes> {
    shear_force: V<R>,
    bend_moment: V<R>,
    twist_moment: R,
    force_on_a: V<R>,
    torque_on_a: V<R>,
    damped: R,
    fails: R::Mask,
}

impl<R: Lanes> Block<R> {
    /// Field by field with the processor's gather instruction.
    ///
    /// # Safety
    /// The slots `a` and `b` name exist.
    #[inline(always)]
    unsafe fn gather(cx: &PassContext, first: usize, width: usize, springs: &StateBlock) -> Self {
        let p = cx.particles;
        let lane = |l: usize| l.min(width - 1);
        let ia: [usize; LANES] = std::array::from_fn(|l| cx.a[first + lane(l)] as usize);
        let ib: [usize; LANES] = std::array::from_fn(|l| cx.b[first + lane(l)] as usize);
        // SAFETY (every gather): the caller's slots, lanes within `states`, fields of Reals.
        unsafe {
            // The effective masses of two free elements in lanes; pairs with a clamped,
            // prescribed or crushed element take pair_inertia's value.
            let (mi, mj): (R, R) = (gather_field(&p.masses, 0, &ia), gather_field(&p.masses, 0, &ib));
            let (qi, qj): (R, R) = (gather_field(&p.inertias, 0, &ia), gather_field(&p.inertias, 0, &ib));
            let mut mass = mi.mul(mj).div(mi.add(mj));
            let mut inertia = qi.mul(qj).div(qi.add(qj));
            if (0..LANES).any(|l| p.kinds[ia[l]] != ParticleKind::Free || p.kinds[ib[l]] != ParticleKind::Free) {
                let (mut m, mut q) = (mass.to_array(), inertia.to_array());
                for l in 0..LANES {
                    if p.kinds[ia[l]] != ParticleKind::Free || p.kinds[ib[l]] != ParticleKind::Free {
                        (m[l], q[l]) = World::pair_inertia(p, ia[l], ib[l]);
                    }
                }
                (mass, inertia) = (R::from_array(m), R::from_array(q));
            }
            Block {
                pa: gather_vectors(&p.positions, 0, &ia),
                pb: gather_vectors(&p.positions, 0, &ib),
                va: gather_vectors(&p.velocities, 0, &ia),
                vb: gather_vectors(&p.velocities, 0, &ib),
                wa: gather_vectors(&p.angular_velocities, 0, &ia),
                wb: gather_vectors(&p.angular_velocities, 0, &ib),
                ra: gather_field(&p.radii, 0, &ia),
                rb: gather_field(&p.radii, 0, &ib),
                mass,
                inertia,
                rest_length: R::from_array(std::array::from_fn(|l| cx.rest_lengths[first + lane(l)])),
                shear_force: V::from_components(springs.shear_force.map(R::from_array)),
                bend_moment: V::from_components(springs.bend_moment.map(R::from_array)),
                twist_moment: R::from_array(springs.twist_moment),
            }
        }
    }

    /// [`BondLaw::update`] in lanes, line for line.
    #[inline(always)]
    fn update(&self, law: &BondLaw, dt: Real, crushing_strength: Real) -> BlockUpdate<R> {
        let p = &law.p;
        let s = R::splat;
        let b = self;
        let d = b.pb.sub(b.pa);
        let dist = d.dot(d).sqrt();
        let n = d.scale(s(1.0).div(dist));
        let rbar = s(p.radius_multiplier).mul(b.ra.min(b.rb));
        let r2 = rbar.mul(rbar);
        let area = s(PI).mul(r2);
        let inertia = s(0.25 * PI).mul(r2).mul(r2);
        let polar = s(2.0).mul(inertia);
        let per_area = s(1.0).div(area);
        let bend_factor = rbar.div(inertia);
        let kn = s(p.modulus).div(b.rest_length);
        let ks = kn.mul(s(law.shear_over_normal));
        let centre = b.pa.add(n.scale(b.ra.add(s(0.5).mul(dist.sub(b.ra).sub(b.rb)))));
        let vrel = b.vb.add(b.wb.cross(centre.sub(b.pb))).sub(b.va.add(b.wa.cross(centre.sub(b.pa))));
        let vn = vrel.dot(n);
        let vs = vrel.sub(n.scale(vn));
        let wrel = b.wb.sub(b.wa);
        let wt = wrel.dot(n);
        let wbend = wrel.sub(n.scale(wt));

        let normal_force = kn.mul(area).mul(dist.sub(b.rest_length));
        let shear_force = b.shear_force.project_keep_length(n).add(vs.scale(ks.mul(area).mul(s(dt))));
        let twist_moment = b.twist_moment.add(ks.mul(polar).mul(wt).mul(s(dt)));
        let bend_moment = b.bend_moment.project_keep_length(n).add(wbend.scale(kn.mul(inertia).mul(s(dt))));

        let sigma = normal_force.mul(per_area).add(bend_moment.dot(bend_moment).sqrt().mul(bend_factor));
        let tau =
            shear_force.dot(shear_force).sqrt().mul(per_area).add(twist_moment.abs().mul(s(0.5).mul(bend_factor)));
        let compression = normal_force.neg().mul(per_area).max(s(0.0));
        let tau_strength = s(p.shear_strength).add(s(p.friction).mul(compression));
        let tensile = sigma.gt(s(p.normal_strength));
        let sheared = tau.gt(tau_strength);
        let crushed = compression.gt(s(crushing_strength));
        let fails = R::or(R::or(tensile, sheared), crushed);

        let (mut damp_n, mut damp_s, mut damp_t, mut damp_b) = (s(0.0), V::zero(), s(0.0), V::zero());
        let mut damped = s(0.0);
        if p.damping_ratio > 0.0 {
            let z2 = s(2.0 * p.damping_ratio);
            let cn = z2.mul(b.mass.mul(kn).mul(area).sqrt());
            let cb = z2.mul(b.inertia.mul(kn).mul(inertia).sqrt());
            damp_n = cn.mul(vn);
            damp_s = vs.scale(cn.mul(s(law.shear_ratio)));
            damp_t = cb.mul(s(law.twist_ratio)).mul(wt);
            damp_b = wbend.scale(cb);
            damped = damp_n.mul(vn).add(damp_s.dot(vs)).add(damp_t.mul(wt)).add(damp_b.dot(wbend)).mul(s(dt));
        }

        let shear_total = shear_force.add(damp_s);
        let force_on_a = n.scale(normal_force.add(damp_n)).add(shear_total);
        let torque_on_a =
            centre.sub(b.pa).cross(shear_total).add(n.scale(twist_moment.add(damp_t))).add(bend_moment).add(damp_b);
        BlockUpdate { shear_force, bend_moment, twist_moment, force_on_a, torque_on_a, damped, fails }
    }
}

#[cfg(test)]
mod tests {
    use crate::Vec3;
    use crate::kernel::Kernel;

    /// The standard problem with weak bonds and a crushing strength, so that bonds break in
    /// tension, shear and crushing within a few hundred steps, with clamped elements and a
    /// partial last block.
    fn breaking_sheet(kernel: Kernel) -> crate::World {
        let mut w = crate::bench::standard_problem(9, 5);
        w.bond_parameters.normal_strength = 2e3;
        w.bond_parameters.shear_strength = 2e3;
        w.material.crushing_strength = Some(4e3);
        w.structures[0].motion =
            crate::structures::Motion::Tow { velocity: crate::Vec3::new(1.0, 0.0, 0.3), start: 0.0, ramp: 0.0 };
        w.set_kernel(kernel).unwrap();
        assert_ne!(w.bonds.len() % super::super::lanes::LANES, 0, "the last block should be partial");
        w
    }

    #[test]
    fn every_kernel_the_processor_runs_gives_the_scalar_kernels_bits() {
        let run = |kernel| {
            let mut w = breaking_sheet(kernel);
            for _ in 0..2500 {
                w.step().unwrap();
            }
            w
        };
        let reference = run(Kernel::Scalar);
        let modes: std::collections::BTreeSet<_> = reference.breaks.iter().map(|b| b.mode.as_str()).collect();
        assert!(modes.len() == 3 && reference.broken > 50, "{} broken, modes {modes:?}", reference.broken);
        let bits = |w: &crate::World| -> Vec<u64> {
            let p = &w.particles;
            let vectors = p.positions.iter().chain(&p.velocities).chain(&p.angular_velocities);
            let springs =
                w.bonds.states.iter().flat_map(|s| [s.shear_force, s.bend_moment, Vec3::splat(s.twist_moment)]);
            vectors.chain(springs.collect::<Vec<_>>().iter()).flat_map(|v| v.to_array()).map(f64::to_bits).collect()
        };
        let available = Kernel::available();
        println!("kernels on this processor: {available:?}; {} bonds broken", reference.broken);
        for kernel in available.into_iter().filter(|&k| k != Kernel::Scalar) {
            let w = run(kernel);
            assert_eq!(w.kernel(), kernel);
            assert_eq!(w.breaks, reference.breaks, "{kernel}: the failures differ");
            assert!(bits(&w) == bits(&reference), "{kernel}: the state differs from the scalar kernel's");
            assert_eq!(w.energy.bond_damping.to_bits(), reference.energy.bond_damping.to_bits());
            assert_eq!(w.energy.fracture.to_bits(), reference.energy.fracture.to_bits());
        }
    }
}

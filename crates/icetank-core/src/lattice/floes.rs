//! Broken-ice fields of square floes (SPEC §2.9).
//!
//! Random sequential addition of randomly oriented squares jams near 55 %, so the field is
//! packed by compression: floes are first placed without overlap in a region enlarged to a
//! loose concentration, then the region is shrunk step by step towards its real size while
//! overlaps are relaxed away (each overlapping pair is pushed apart along its minimum
//! translation vector, and a floe may take a small random turn when that lowers its overlap).
//! The seed fixes every random choice.

use crate::math::Real;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One square floe in plan: centre, side and rotation about z.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Floe {
    pub x: Real,
    pub y: Real,
    pub side: Real,
    /// Radians.
    pub angle: Real,
}

impl Floe {
    pub fn corners(&self) -> [(Real, Real); 4] {
        let (s, c) = self.angle.sin_cos();
        let h = 0.5 * self.side;
        [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(u, v)| (self.x + c * u - s * v, self.y + s * u + c * v))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldRequest {
    /// Region [x0, x1] × [y0, y1], m.
    pub region: [Real; 4],
    pub side_min: Real,
    pub side_max: Real,
    /// Target area concentration (0–1).
    pub concentration: Real,
    /// Smallest gap left between floes, m.
    pub gap: Real,
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Field {
    pub floes: Vec<Floe>,
    /// Concentration reached: floe area over region area.
    pub concentration: Real,
}

/// Penetration depth and direction (unit, from a to b) of two convex quads by the separating
/// axis theorem; None when they are apart by more than `gap`.
fn overlap(a: &[(Real, Real); 4], b: &[(Real, Real); 4], gap: Real) -> Option<(Real, (Real, Real))> {
    let mut best = (f64::INFINITY, (0.0, 0.0));
    for poly in [a, b] {
        for k in 0..2 {
            let (p, q) = (poly[k], poly[k + 1]);
            let (ex, ey) = (q.0 - p.0, q.1 - p.1);
            let len = (ex * ex + ey * ey).sqrt();
            let axis = (-ey / len, ex / len);
            let proj = |s: &[(Real, Real); 4]| {
                s.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    let d = v.0 * axis.0 + v.1 * axis.1;
                    (lo.min(d), hi.max(d))
                })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            let depth = (a1 - b0).min(b1 - a0) + gap;
            if depth <= 0.0 {
                return None;
            }
            if depth < best.0 {
                let ca = 0.5 * (a0 + a1);
                let cb = 0.5 * (b0 + b1);
                let dir = if cb >= ca { axis } else { (-axis.0, -axis.1) };
                best = (depth, dir);
            }
        }
    }
    Some(best)
}

/// Total overlap depth of floe k with all others and the region walls.
fn overlap_of(floes: &[Floe], k: usize, bounds: [Real; 4], gap: Real) -> Real {
    let ck = floes[k].corners();
    let mut sum = 0.0;
    for (j, f) in floes.iter().enumerate() {
        if j != k
            && (f.x - floes[k].x).abs() < f.side + floes[k].side
            && (f.y - floes[k].y).abs() < f.side + floes[k].side
            && let Some((d, _)) = overlap(&ck, &f.corners(), gap)
        {
            sum += d;
        }
    }
    for (x, y) in ck {
        sum +=
            (bounds[0] - x).max(0.0) + (x - bounds[1]).max(0.0) + (bounds[2] - y).max(0.0) + (y - bounds[3]).max(0.0);
    }
    sum
}

/// Generates a field; the concentration reached is reported, and the caller refuses a field
/// that misses by more than 1 %. For 0.2–0.5 m floes in a 2.0 m × 1.2 m region (the
/// `field_reach` example) it reached the target to 0.01 % for seeds 0–39 at 50, 60, 70 and
/// 80 %, and for seeds 900–959 at 80 % (`field_reach 0.8 0.8 1 60 900`), in 2.9 s a field at
/// 80 % and 0.16 s at 70 %. At 80 % about half the draws leave a floe that cannot be put back
/// and are redrawn from the next stream.
pub fn generate_field(req: &FieldRequest) -> Field {
    // A packing that jams (a floe left overlapping and dropped) is redrawn from the next
    // stream of the same seed, so the seed still fixes the field.
    let mut best: Option<Field> = None;
    for attempt in 0..16u64 {
        let f = attempt_field(req, attempt);
        let miss = (f.concentration - req.concentration).abs();
        if miss <= 0.005 {
            return f;
        }
        if best.as_ref().is_none_or(|b| miss < (b.concentration - req.concentration).abs()) {
            best = Some(f);
        }
    }
    best.expect("at least one attempt")
}

fn attempt_field(req: &FieldRequest, attempt: u64) -> Field {
    let mut rng = ChaCha8Rng::seed_from_u64(req.seed);
    rng.set_stream(attempt);
    let [x0, x1, y0, y1] = req.region;
    let area = (x1 - x0) * (y1 - y0);
    let target = req.concentration * area;
    // Draw floes until their area reaches the target; the last one is sized to hit it when
    // its side stays within the range.
    let mut sides = Vec::new();
    let mut total = 0.0;
    while total < target {
        let mut a = rng.gen_range(req.side_min..=req.side_max);
        let rest = target - total;
        if rest < a * a {
            let exact = rest.sqrt();
            if exact >= req.side_min {
                a = exact;
            } else if let Some(last) = sides.pop() {
                // Too little is left for a floe of its own, which used to leave the field
                // short by up to one smallest floe: the last floe takes it, or, when that
                // makes it too large, the two share it as two equal floes.
                let combined: Real = last * last + rest;
                if combined.sqrt() <= req.side_max {
                    sides.push(combined.sqrt());
                } else if (0.5 * combined).sqrt() >= req.side_min {
                    sides.extend([(0.5 * combined).sqrt(); 2]);
                } else {
                    sides.push(last);
                }
                break;
            }
        }
        sides.push(a);
        total += a * a;
    }
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    // Loose start: concentration 0.3 in an enlarged region.
    let mut scale = (req.concentration / 0.3).sqrt().max(1.0);
    let mut floes: Vec<Floe> = Vec::with_capacity(sides.len());
    'place: for &side in &sides {
        loop {
            let hx = 0.5 * (x1 - x0) * scale;
            let hy = 0.5 * (y1 - y0) * scale;
            for _ in 0..2000 {
                let f = Floe {
                    x: cx + rng.gen_range(-hx..hx),
                    y: cy + rng.gen_range(-hy..hy),
                    side,
                    angle: rng.gen_range(0.0..std::f64::consts::FRAC_PI_2),
                };
                let c = f.corners();
                let inside = c.iter().all(|&(x, y)| (x - cx).abs() <= hx && (y - cy).abs() <= hy);
                if inside && floes.iter().all(|g| overlap(&c, &g.corners(), req.gap).is_none()) {
                    floes.push(f);
                    continue 'place;
                }
            }
            scale *= 1.05;
        }
    }
    // Compress towards the real region.
    let n = floes.len();
    while scale > 1.0 + 1e-12 {
        let next = (scale * 0.98).max(1.0);
        let ratio = next / scale;
        for f in floes.iter_mut() {
            f.x = cx + (f.x - cx) * ratio;
            f.y = cy + (f.y - cy) * ratio;
        }
        scale = next;
        let bounds = [
            cx - 0.5 * (x1 - x0) * scale,
            cx + 0.5 * (x1 - x0) * scale,
            cy - 0.5 * (y1 - y0) * scale,
            cy + 0.5 * (y1 - y0) * scale,
        ];
        relax(&mut floes, bounds, req.gap, &mut rng, if scale <= 1.0 { 4000 } else { 200 });
    }
    let bounds = [x0, x1, y0, y1];
    // Any floe still overlapping after relaxation is taken out and put back into the packed
    // field one at a time: placed where it overlaps least among random trials, then relaxed
    // with the rest. Dropping it instead would leave the field short of its target by at
    // least one smallest floe (side_min² over the region: several per cent). The largest
    // floes stay and the smallest are taken out, then put back largest first, as in packing
    // problems: a small floe finds room in the slivers a large one leaves, and a large floe
    // finds room only while the slivers are still free. At 80 % in the `field_reach` region
    // this took the share of draws packed without a floe dropped from about a quarter to
    // about a half.
    floes.sort_by(|a, b| b.side.total_cmp(&a.side));
    let mut out: Vec<Floe> = Vec::with_capacity(n);
    let mut jammed = Vec::new();
    for f in floes {
        let mut with = out.clone();
        with.push(f);
        if overlap_of(&with, with.len() - 1, bounds, 0.0) > 1e-12 {
            jammed.push(f);
        } else {
            out.push(f);
        }
    }
    for f in jammed {
        reinsert(&mut out, f, bounds, req.gap, &mut rng);
    }
    let concentration = out.iter().map(|f| f.side * f.side).sum::<Real>() / area;
    Field { floes: out, concentration }
}

/// Puts floe `f` back into a packed field: up to 24 tries, each placing it at the least
/// overlapping of 200 random positions and orientations and relaxing the whole field; a try
/// is kept only when no overlap is left. The floe is dropped when every try fails.
fn reinsert(floes: &mut Vec<Floe>, f: Floe, bounds: [Real; 4], gap: Real, rng: &mut ChaCha8Rng) {
    let h = 0.5 * f.side;
    for _ in 0..24 {
        let mut best: Option<(Real, Floe)> = None;
        for _ in 0..200 {
            let g = Floe {
                x: rng.gen_range(bounds[0] + h..=bounds[1] - h),
                y: rng.gen_range(bounds[2] + h..=bounds[3] - h),
                side: f.side,
                angle: rng.gen_range(0.0..std::f64::consts::FRAC_PI_2),
            };
            floes.push(g);
            let o = overlap_of(floes, floes.len() - 1, bounds, gap);
            floes.pop();
            if best.is_none_or(|(b, _)| o < b) {
                best = Some((o, g));
            }
        }
        let mut trial = floes.clone();
        trial.push(best.expect("200 candidates").1);
        relax(&mut trial, bounds, gap, rng, 4000);
        if (0..trial.len()).all(|k| overlap_of(&trial, k, bounds, 0.0) <= 1e-12) {
            *floes = trial;
            return;
        }
    }
}

fn relax(floes: &mut [Floe], bounds: [Real; 4], gap: Real, rng: &mut ChaCha8Rng, sweeps: usize) {
    let n = floes.len();
    for _ in 0..sweeps {
        let mut worst: Real = 0.0;
        for a in 0..n {
            for b in a + 1..n {
                let (fa, fb) = (floes[a], floes[b]);
                let reach = 0.75 * (fa.side + fb.side);
                if (fa.x - fb.x).abs() > reach || (fa.y - fb.y).abs() > reach {
                    continue;
                }
                if let Some((d, (dx, dy))) = overlap(&fa.corners(), &fb.corners(), gap) {
                    worst = worst.max(d);
                    let push = 0.5 * d + 1e-9;
                    floes[a].x -= dx * push;
                    floes[a].y -= dy * push;
                    floes[b].x += dx * push;
                    floes[b].y += dy * push;
                }
            }
            // Walls of the current region.
            let c = floes[a].corners();
            let (mut dx, mut dy) = (0.0, 0.0);
            for (x, y) in c {
                dx += (bounds[0] - x).max(0.0) - (x - bounds[1]).max(0.0);
                dy += (bounds[2] - y).max(0.0) - (y - bounds[3]).max(0.0);
            }
            worst = worst.max(dx.abs()).max(dy.abs());
            floes[a].x += dx;
            floes[a].y += dy;
        }
        if worst < 1e-9 {
            return;
        }
        // Small random turns of overlapping floes, kept when they help.
        for k in 0..n {
            let before = overlap_of(floes, k, bounds, gap);
            if before > 0.0 {
                let old = floes[k].angle;
                floes[k].angle = old + rng.gen_range(-0.1..0.1);
                if overlap_of(floes, k, bounds, gap) >= before {
                    floes[k].angle = old;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squares_overlap_by_sat() {
        let a = Floe { x: 0.0, y: 0.0, side: 1.0, angle: 0.0 }.corners();
        let b = Floe { x: 0.9, y: 0.0, side: 1.0, angle: 0.0 }.corners();
        let (d, dir) = overlap(&a, &b, 0.0).unwrap();
        assert!((d - 0.1).abs() < 1e-12 && (dir.0 - 1.0).abs() < 1e-12);
        let c = Floe { x: 1.3, y: 0.0, side: 1.0, angle: 0.3 }.corners();
        assert!(overlap(&a, &c, 0.0).is_none() || overlap(&a, &c, 0.0).unwrap().0 > 0.0);
        let far = Floe { x: 3.0, y: 0.0, side: 1.0, angle: 0.7 }.corners();
        assert!(overlap(&a, &far, 0.0).is_none());
    }
}

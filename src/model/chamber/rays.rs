//! The cell quadrature of [`super::zones`] on four samples in lockstep (MODEL.md §7; speed:
//! docs/PERFORMANCE.md "Loaded cycle").
//!
//! [`Chamber::cell_state_on`] is a chain of dependent square roots and divisions per node (the
//! exact crossing of the horizontal ray with the linear mantle piece, then the normal); one
//! (zone, sector) cell is evaluated at every sample of the period. Here four samples run in
//! lockstep on [`F64x4`]: every lane performs exactly the operations of the scalar fast path, in
//! the same order, so the results are the same bit for bit (`lockstep_gaps_and_cell_states_match_the_scalar_ones`
//! below). A lane whose fast path does not apply (no single root on the piece, an unbounded end
//! piece, a nearly horizontal surface) takes the scalar search of [`Chamber::mantle_point`] for
//! that node; any failure there re-runs the four samples one by one, so errors name the same
//! sample and node as the scalar loop.

use crate::model::lane::{with_widest_lanes, F64x4, Lane, BATCH};

use super::cells::{Bands, CellState};
use super::gap::{Chamber, GapFailure, GapFailureAt, MIN_RADIAL_NORMAL, PROFILE_TOLERANCE};
use super::motion::MantleSample;

/// A 3-vector of lanes, written out (nalgebra's generic operations are not all inlined into
/// the AVX2 variant); each operation is the one nalgebra performs, in its order.
#[derive(Clone, Copy)]
struct V3<S>([S; 3]);

impl<S: Lane> V3<S> {
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        V3([self.0[0] + o.0[0], self.0[1] + o.0[1], self.0[2] + o.0[2]])
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        V3([self.0[0] - o.0[0], self.0[1] - o.0[1], self.0[2] - o.0[2]])
    }
    #[inline(always)]
    fn scale(self, k: S) -> Self {
        V3([self.0[0] * k, self.0[1] * k, self.0[2] * k])
    }
    #[inline(always)]
    fn neg(self) -> Self {
        V3([-self.0[0], -self.0[1], -self.0[2]])
    }
    /// nalgebra's `dot` of 3-vectors: `a + b + c`.
    #[inline(always)]
    fn dot(self, o: Self) -> S {
        self.0[0] * o.0[0] + self.0[1] * o.0[1] + self.0[2] * o.0[2]
    }
    /// nalgebra's `cross`.
    #[inline(always)]
    fn cross(self, b: Self) -> Self {
        let [ax, ay, az] = self.0;
        let [bx, by, bz] = b.0;
        V3([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])
    }
}

/// `m v` row by row as nalgebra computes it (`m₀ v.x + m₁ v.y + m₂ v.z`); `m[r][c]`.
#[inline(always)]
fn mat_vec<S: Lane>(m: &[[S; 3]; 3], v: V3<S>) -> V3<S> {
    let row = |r: usize| m[r][0] * v.0[0] + m[r][1] * v.0[1] + m[r][2] * v.0[2];
    V3([row(0), row(1), row(2)])
}

/// The samples of `chunk` (≤ [`BATCH`]) packed into lanes (unused lanes repeat the last).
struct Frame<S> {
    rotation: [[S; 3]; 3],
    transpose: [[S; 3]; 3],
    position: V3<S>,
    velocity: V3<S>,
    angular_velocity: V3<S>,
}

impl Frame<F64x4> {
    #[inline(always)]
    fn pack(chunk: &[MantleSample]) -> Self {
        let lane = |j: usize| &chunk[j.min(chunk.len() - 1)];
        let [m0, m1, m2, m3] = [lane(0), lane(1), lane(2), lane(3)];
        let rot = |r: usize, c: usize| {
            F64x4([m0.rotation[(r, c)], m1.rotation[(r, c)], m2.rotation[(r, c)], m3.rotation[(r, c)]])
        };
        let vec =
            |v: [&crate::model::math::Vec3; BATCH]| V3([0, 1, 2].map(|k| F64x4([v[0][k], v[1][k], v[2][k], v[3][k]])));
        Self {
            rotation: [
                [rot(0, 0), rot(0, 1), rot(0, 2)],
                [rot(1, 0), rot(1, 1), rot(1, 2)],
                [rot(2, 0), rot(2, 1), rot(2, 2)],
            ],
            transpose: [
                [rot(0, 0), rot(1, 0), rot(2, 0)],
                [rot(0, 1), rot(1, 1), rot(2, 1)],
                [rot(0, 2), rot(1, 2), rot(2, 2)],
            ],
            position: vec([&m0.position, &m1.position, &m2.position, &m3.position]),
            velocity: vec([&m0.velocity, &m1.velocity, &m2.velocity, &m3.velocity]),
            angular_velocity: vec([
                &m0.angular_velocity,
                &m1.angular_velocity,
                &m2.angular_velocity,
                &m3.angular_velocity,
            ]),
        }
    }
}

/// The samples of a motion packed four by four, once, for every sector, cell and height that
/// runs over them (the mantle pose of a sample is the same for all of them).
pub(crate) struct Frames<'a> {
    samples: &'a [MantleSample],
    packed: Vec<Frame<F64x4>>,
}

impl<'a> Frames<'a> {
    pub(crate) fn new(samples: &'a [MantleSample]) -> Self {
        let packed = samples.chunks_exact(BATCH).map(Frame::pack).collect();
        Self { samples, packed }
    }
}

impl Chamber {
    /// [`Self::cell_state_on`] at every sample of `samples` in order, into `out` (cleared first);
    /// the same numbers bit for bit (module docs). On failure, the index of the sample.
    pub(crate) fn cell_states_on(
        &self,
        frames: &Frames,
        bands: &Bands,
        s: usize,
        out: &mut Vec<CellState>,
    ) -> Result<(), (usize, GapFailureAt)> {
        out.clear();
        with_widest_lanes(
            #[inline(always)]
            || {
                for (c, chunk) in frames.samples.chunks(BATCH).enumerate() {
                    let i0 = c * BATCH;
                    // No closure here: it would be compiled apart, without AVX2 (67 % of the
                    // loaded example ran in SSE2 so, docs/PERFORMANCE.md).
                    let lanes = match frames.packed.get(c) {
                        Some(f) => self.cell_states_batch(f, chunk, bands, s),
                        None => None,
                    };
                    match lanes {
                        Some(states) => out.extend_from_slice(&states),
                        None => {
                            for (k, m) in chunk.iter().enumerate() {
                                out.push(self.cell_state_on(m, bands, s).map_err(|e| (i0 + k, e))?);
                            }
                        }
                    }
                }
                Ok(())
            },
        )
    }

    /// Four samples' cell states in lockstep, or `None` when a node fails in some lane (the
    /// caller then re-runs them one by one for the error).
    #[inline(always)]
    fn cell_states_batch(
        &self,
        f: &Frame<F64x4>,
        chunk: &[MantleSample],
        bands: &Bands,
        s: usize,
    ) -> Option<[CellState; BATCH]> {
        type S = F64x4;
        let theta = self.sector_angle(s);
        let cs = (theta.cos(), theta.sin());
        let (c, sn) = (S::splat(cs.0), S::splat(cs.1));
        let w = S::splat(bands.weight);
        let zero = S::splat(0.0);
        let one = S::splat(1.0);
        // As cell_state_on: a = Rᵀ e_r(θ), e_z in the mantle frame, b0 = −Rᵀ p.
        let a = mat_vec(&f.transpose, V3([c, sn, zero]));
        let ez = mat_vec(&f.transpose, V3([zero, zero, one]));
        let b0 = mat_vec(&f.transpose, f.position).neg();
        let (mut volume, mut volume_rate, mut area) = (zero, zero, zero);
        let (mut force, mut moment) = (V3([zero; 3]), V3([zero; 3]));
        let mut guess = S::splat(bands.nodes.first().map_or(0.0, |n| n.1));
        let tol = S::splat(PROFILE_TOLERANCE);
        // Each lane's mantle segment at the previous node, where the next search starts.
        let mut segments = [0usize; BATCH];
        for &(z, r_c) in &bands.nodes {
            let zl = S::splat(z);
            let rcl = S::splat(r_c);
            let b = b0.add(ez.scale(zl));
            // piece_root, lane by lane: the piece holding the ray at the guess.
            let at = b.0[2] + a.0[2] * guess;
            // Written out, neither `array::from_fn` nor a closure: both are compiled apart (14 %).
            let mantle = &self.mantle;
            let pieces: [_; BATCH] = [
                mantle.piece_near(at.lane(0), &mut segments[0]),
                mantle.piece_near(at.lane(1), &mut segments[1]),
                mantle.piece_near(at.lane(2), &mut segments[2]),
                mantle.piece_near(at.lane(3), &mut segments[3]),
            ];
            let z0 = S::from_lanes(|j| pieces[j].z0);
            let r0 = S::from_lanes(|j| pieces[j].r0);
            let slope = S::from_lanes(|j| pieces[j].slope);
            let from = S::from_lanes(|j| pieces[j].from);
            let to = S::from_lanes(|j| pieces[j].to);
            let v1 = slope * a.0[2];
            let v0 = r0 + slope * (b.0[2] - z0);
            let qa = a.0[0] * a.0[0] + a.0[1] * a.0[1] - v1 * v1;
            let qb = a.0[0] * b.0[0] + a.0[1] * b.0[1] - v0 * v1;
            let qc = b.0[0] * b.0[0] + b.0[1] * b.0[1] - v0 * v0;
            let discriminant = qb * qb - qa * qc;
            // `discriminant ≥ 0` is false for NaN, as piece_root's `is_nan() || < 0` rejects.
            let mut ok = S::mask_and(discriminant.ge(zero), S::mask_not(qa.equal(zero)));
            let q = -(qb + Lane::signum(qb) * discriminant.sqrt());
            ok = S::mask_and(ok, S::mask_not(q.equal(zero)));
            let on_piece = |rho: S| {
                let zeta = b.0[2] + a.0[2] * rho;
                let inside = S::mask_and(rho.gt(zero), rcl.gt(rho));
                let radius = (v0 + v1 * rho).ge(zero);
                let span = S::mask_and(zeta.ge(from - tol), (to + tol).ge(zeta));
                S::mask_and(S::mask_and(inside, radius), span)
            };
            let (r1, r2) = (q / qa, qc / q);
            let (on1, on2) = (on_piece(r1), on_piece(r2));
            let single = S::mask_or(S::mask_and(on1, S::mask_not(on2)), S::mask_and(on2, S::mask_not(on1)));
            ok = S::mask_and(ok, single);
            let rho = S::select(on1, r1, r2);
            // cell_state_on's fast path on that root.
            let x = b.add(a.scale(rho));
            let r = r0 + slope * (x.0[2] - z0);
            ok = S::mask_and(ok, S::mask_and(from.is_finite(), to.is_finite()));
            ok = S::mask_and(ok, r.gt(zero));
            let norm = (one + slope * slope).sqrt();
            let nm = V3([x.0[0] / r, x.0[1] / r, -slope]);
            let rotated = mat_vec(&f.rotation, nm);
            let mut normal = V3([rotated.0[0] / norm, rotated.0[1] / norm, rotated.0[2] / norm]);
            let mut radial_normal = normal.0[0] * c + normal.0[1] * sn;
            ok = S::mask_and(ok, radial_normal.ge(S::splat(MIN_RADIAL_NORMAL)));
            let mut rho = rho;
            if !S::all(ok) {
                for j in (0..BATCH).filter(|&j| !S::mask_lane(ok, j)) {
                    let pt = self.mantle_point(&chunk[j], z, cs).ok()?;
                    rho = rho.with_lane(j, pt.rho);
                    radial_normal = radial_normal.with_lane(j, pt.radial_normal);
                    for k in 0..3 {
                        normal.0[k] = normal.0[k].with_lane(j, pt.normal[k]);
                    }
                }
            }
            guess = rho;
            let xb = V3([rho * c, rho * sn, zl]);
            let da = rho / radial_normal * w;
            let fv = normal.neg().scale(da);
            let arm = xb.sub(f.position);
            volume += S::splat(0.5) * (rcl * rcl - rho * rho) * w;
            volume_rate -= normal.dot(f.velocity.add(f.angular_velocity.cross(arm))) * da;
            force = force.add(fv);
            moment = moment.add(arm.cross(fv));
            area += da;
        }
        let v3 = |v: &V3<S>, j: usize| crate::model::math::Vec3::new(v.0[0].lane(j), v.0[1].lane(j), v.0[2].lane(j));
        Some(std::array::from_fn(|j| CellState {
            volume: volume.lane(j),
            volume_rate: volume_rate.lane(j),
            force: v3(&force, j),
            moment: v3(&moment, j),
            area: area.lane(j),
        }))
    }
}

impl Chamber {
    /// [`Chamber::normal_gap`] at every sample of `samples` in order, into `out` (one per
    /// sample), four samples in lockstep: the same numbers bit for bit. On failure the index of
    /// the sample (the first one, as the scalar loop finds it).
    pub(crate) fn normal_gaps(
        &self,
        frames: &Frames,
        z: f64,
        cs: (f64, f64),
        out: &mut [f64],
    ) -> Result<(), (usize, GapFailure)> {
        type S = F64x4;
        // The concave radius depends on the height only.
        let (r_c, _) = self.concave.radius_clamped(z);
        let p = V3([S::splat(r_c * cs.0), S::splat(r_c * cs.1), S::splat(z)]);
        with_widest_lanes(
            #[inline(always)]
            || {
                for (c, (chunk, gaps)) in frames.samples.chunks(BATCH).zip(out.chunks_mut(BATCH)).enumerate() {
                    if let Some(f) = frames.packed.get(c) {
                        let x = mat_vec(&f.transpose, p.sub(f.position));
                        let d = self.mantle.signed_distance_batch((x.0[0] * x.0[0] + x.0[1] * x.0[1]).sqrt(), x.0[2]);
                        // A gap not above zero (or NaN) goes the scalar way, which names the failure.
                        if S::all(d.gt(S::splat(0.0))) {
                            gaps.copy_from_slice(&d.0);
                            continue;
                        }
                    }
                    for (k, (m, g)) in chunk.iter().zip(gaps.iter_mut()).enumerate() {
                        *g = self.normal_gap(m, z, cs).map_err(|e| (c * BATCH + k, e))?;
                    }
                }
                Ok(())
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::chamber::{CycleMotion, LinerProfile};
    use crate::model::pose::PoseState;

    /// The lockstep quadrature equals the scalar one bit for bit, on a tilted, offset, gyrating
    /// mantle of three pieces (the root moves between pieces), with a sample count that leaves a
    /// partial last batch.
    #[test]
    fn lockstep_gaps_and_cell_states_match_the_scalar_ones() {
        let concave = LinerProfile::new(&[(0.0, 0.42), (0.3, 0.33), (0.6, 0.22)]).unwrap();
        let mantle = LinerProfile::new(&[(-0.2, 0.36), (0.05, 0.30), (0.2, 0.24), (0.7, 0.05)]).unwrap();
        let chamber =
            Chamber { concave, mantle, feed_level: 0.55, sectors: 12, bands_per_zone: 6 }.validated().unwrap();
        let n = 203;
        let times: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
        let poses: Vec<PoseState> = times
            .iter()
            .map(|&t| {
                let phase = std::f64::consts::TAU * t;
                let mut p = PoseState::at_rest(nalgebra::Vector6::zeros());
                p.q[0] = 0.004 * phase.cos();
                p.q[1] = 0.003 * phase.sin();
                p.q[2] = 0.01 + 0.002 * (2.0 * phase).sin();
                p.q[3] = 0.01 * phase.sin();
                p.q[4] = -0.012 * phase.cos();
                p.q[5] = 0.3 * phase;
                p.q_dot[0] = -0.004 * std::f64::consts::TAU * phase.sin();
                p.q_dot[3] = 0.01 * std::f64::consts::TAU * phase.cos();
                p.q_dot[5] = 0.3 * std::f64::consts::TAU;
                p
            })
            .collect();
        let motion = CycleMotion::new(&times, &poses, 1.0).unwrap();
        // Normal gaps, also near the mantle's piece ends (the neighbouring pieces searched).
        let mut gaps = vec![0.0; n];
        for z in [0.02, 0.049, 0.05, 0.051, 0.2, 0.33, 0.55] {
            for s in 0..chamber.sectors {
                let cs = (chamber.sector_angle(s).cos(), chamber.sector_angle(s).sin());
                chamber.normal_gaps(&Frames::new(motion.samples()), z, cs, &mut gaps).unwrap();
                for (m, lanes) in motion.samples().iter().zip(&gaps) {
                    assert_eq!(lanes.to_bits(), chamber.normal_gap(m, z, cs).unwrap().to_bits(), "z {z}");
                }
            }
        }
        let mut out = Vec::new();
        for (bottom, top) in [(0.02, 0.1), (0.1, 0.33), (0.33, 0.55)] {
            let bands = Bands::new(&chamber, bottom, top);
            for s in 0..chamber.sectors {
                chamber.cell_states_on(&Frames::new(motion.samples()), &bands, s, &mut out).unwrap();
                assert_eq!(out.len(), n);
                for (m, lanes) in motion.samples().iter().zip(&out) {
                    let scalar = chamber.cell_state_on(m, &bands, s).unwrap();
                    assert_eq!(format!("{lanes:?}"), format!("{scalar:?}"));
                    assert_eq!(lanes.volume.to_bits(), scalar.volume.to_bits());
                    assert_eq!(lanes.volume_rate.to_bits(), scalar.volume_rate.to_bits());
                }
            }
        }
    }
}

//! The per-particle Kalman filter of the Rao-Blackwellised filter (twin of
//! `shaders/shared/kf.wgsl`): the state `x_l = [v_body (3), p_ned (3), b_a
//! (3)]` that is linear and Gaussian given a particle's attitude path, its
//! packed symmetric 9x9 covariance, the prediction through one IMU step and
//! the scalar Joseph-form update, all in f32 in one fixed order of
//! operations (the shader's, line for line).
//!
//! Packed storage: the upper triangle row by row, `P[a][b]` (`a <= b`) at
//! [`sym`]`(a, b) = 9 a - a (a - 1) / 2 + (b - a)`, 45 values.
//!
//! Prediction (the particle's propagation, [`super::propagate`]'s Heun and
//! trapezoid steps, is linear in `(v, b_a)` given `omega` and `R`, so its
//! Jacobian is exact, not a linearisation): with `W = [omega]x`, `h = dt`,
//! `G = h (I - h/2 W)`,
//!
//! ```text
//! Phi_vv = I - h W + h^2/2 W W      Phi_vb = -G
//! Phi_pv = h/2 (R0 + R1 Phi_vv)     Phi_pb = -h/2 R1 G      Phi_pp = Phi_bb = I
//! P <- Phi P Phi^T + Q,  Q = s_a^2 [G; M] [G; M]^T (+ s_ba^2 I on b_a),  M = h/2 R1 G
//! ```
//!
//! `s_a` is the per-step 1-sigma of the accelerometer noise (its mean over the
//! step) and `s_ba` the accelerometer-bias walk's increment over the step.
//!
//! Update (scalar measurement `z = h . x + noise`, variance `r`): `c = P h`,
//! `s = h . c + r`, `k = c / s`, `x += k (z - h . x)`, and the Joseph form
//! `P <- (I - k h) P (I - k h)^T + r k k^T`, which for a rank-one `k h` is,
//! element by element, `P_ab - k_a c_b - c_a k_b + s k_a k_b`: symmetric by
//! construction and valid for any gain (the rounding of `k` enters only at
//! second order). The log-likelihood of the innovation `nu` is `-(nu^2 / s +
//! ln s) / 2` (the `2 pi` dropped: common to all particles), with the shared
//! polynomial `ln` ([`crate::rng::ln_positive`]) so the shader's bits follow.

use crate::rng::ln_positive;

/// Dimension of the linear state `[v_body, p_ned, b_a]`.
pub const NL: usize = 9;
/// Packed upper-triangle length, `9 * 10 / 2`.
pub const NSYM: usize = NL * (NL + 1) / 2;
/// Offset of the body velocity in the linear state.
pub const LV: usize = 0;
/// Offset of the position (offset from `p_ref`) in the linear state.
pub const LP: usize = 3;
/// Offset of the accelerometer bias in the linear state.
pub const LB: usize = 6;

/// A 3x3 block, rows.
pub type M3 = [[f32; 3]; 3];
/// Index of `P[a][b]` (either order) in the packed upper triangle.
#[inline(always)]
pub const fn sym(a: usize, b: usize) -> usize {
    let (a, b) = if a <= b { (a, b) } else { (b, a) };
    9 * a - a * a.saturating_sub(1) / 2 + (b - a)
}

/// A 3x3 block over `L` lanes (particles), `m[i][j][l]`: the lanes are
/// independent and each does the scalar arithmetic of its particle in the
/// same order, so the result does not depend on `L` (the scalar functions
/// are `L = 1`); the lane loops are innermost so the compiler vectorises
/// them.
pub type M3L<const L: usize> = [[[f32; L]; 3]; 3];

#[inline(always)]
fn mm<const L: usize>(a: &M3L<L>, b: &M3L<L>) -> M3L<L> {
    let mut o = [[[0.0f32; L]; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            for l in 0..L {
                o[i][j][l] =
                    a[i][0][l] * b[0][j][l] + a[i][1][l] * b[1][j][l] + a[i][2][l] * b[2][j][l];
            }
        }
    }
    o
}

/// `a b^T`.
#[inline(always)]
fn mmt<const L: usize>(a: &M3L<L>, b: &M3L<L>) -> M3L<L> {
    let mut o = [[[0.0f32; L]; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            for l in 0..L {
                o[i][j][l] =
                    a[i][0][l] * b[j][0][l] + a[i][1][l] * b[j][1][l] + a[i][2][l] * b[j][2][l];
            }
        }
    }
    o
}

#[inline(always)]
fn zip<const L: usize>(a: &M3L<L>, b: &M3L<L>, f: impl Fn(f32, f32) -> f32) -> M3L<L> {
    let mut o = [[[0.0f32; L]; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            for l in 0..L {
                o[i][j][l] = f(a[i][j][l], b[i][j][l]);
            }
        }
    }
    o
}

#[inline(always)]
fn add<const L: usize>(a: &M3L<L>, b: &M3L<L>) -> M3L<L> {
    zip(a, b, |x, y| x + y)
}

#[inline(always)]
fn sub<const L: usize>(a: &M3L<L>, b: &M3L<L>) -> M3L<L> {
    zip(a, b, |x, y| x - y)
}

#[inline(always)]
fn scale<const L: usize>(s: f32, a: &M3L<L>) -> M3L<L> {
    zip(a, a, |x, _| s * x)
}

#[inline(always)]
fn transpose<const L: usize>(a: &M3L<L>) -> M3L<L> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// Block `(r, c)` (offsets 0, 3 or 6) of packed covariances, full 3x3.
#[inline(always)]
fn block<const L: usize>(p: &[[f32; L]; NSYM], r: usize, c: usize) -> M3L<L> {
    std::array::from_fn(|i| std::array::from_fn(|j| p[sym(r + i, c + j)]))
}

/// Write block `(r, c)`, `r <= c`: the whole block when `r < c`, its upper
/// triangle when `r == c`.
#[inline(always)]
fn put_block<const L: usize>(p: &mut [[f32; L]; NSYM], r: usize, c: usize, m: &M3L<L>) {
    for i in 0..3 {
        for j in 0..3 {
            if r < c || i <= j {
                p[sym(r + i, c + j)] = m[i][j];
            }
        }
    }
}

/// `[w]x` (so that `[w]x v = w x v`) of every lane.
#[inline(always)]
fn skew3<const L: usize>(w: &[[f32; L]; 3]) -> M3L<L> {
    let z = [0.0f32; L];
    let n = |v: &[f32; L]| v.map(|x| -x);
    [
        [z, n(&w[2]), w[1]],
        [w[2], z, n(&w[0])],
        [n(&w[1]), w[0], z],
    ]
}

/// The prediction of the covariance through one IMU step (see the module
/// docs): `omega` the particle's body rate over the step (rad/s), `r0`,
/// `r1` = `R(q)` (rows) at the step's start and end, `dt` (s), `noise` the
/// step's 1-sigmas `[s_a, s_ba, s_v, s_p]`: the accelerometer noise (its
/// mean over the step, m/s^2), the accelerometer-bias walk's increment
/// (m/s^2), and the extra velocity (m/s) and position (m) walks' increments,
/// added to the diagonal. One particle: [`kf_predict_cov_lanes`] with one
/// lane.
#[inline(always)]
pub fn kf_predict_cov(
    p: &mut [f32; NSYM],
    omega: [f32; 3],
    r0: &M3,
    r1: &M3,
    dt: f32,
    noise: [f32; 4],
) {
    let mut pl: [[f32; 1]; NSYM] = p.map(|x| [x]);
    let lane = |m: &M3| m.map(|r| r.map(|x| [x]));
    kf_predict_cov_lanes(
        &mut pl,
        &omega.map(|x| [x]),
        &lane(r0),
        &lane(r1),
        dt,
        noise,
    );
    *p = pl.map(|x| x[0]);
}

/// [`kf_predict_cov`] of `L` particles at once (lane `l` of every array is
/// particle `l`; the same operations in the same order per lane).
#[inline(always)]
pub fn kf_predict_cov_lanes<const L: usize>(
    p: &mut [[f32; L]; NSYM],
    omega: &[[f32; L]; 3],
    r0: &M3L<L>,
    r1: &M3L<L>,
    dt: f32,
    noise: [f32; 4],
) {
    let [s_a, s_ba, s_v, s_p] = noise;
    let h = dt;
    let hh = 0.5 * dt;
    let w = skew3(omega);
    let ww = mm(&w, &w);
    let (o, z) = ([1.0f32; L], [0.0f32; L]);
    let eye: M3L<L> = [[o, z, z], [z, o, z], [z, z, o]];
    let phi_vv = add(&sub(&eye, &scale(h, &w)), &scale(hh * h, &ww));
    let g = scale(h, &sub(&eye, &scale(hh, &w)));
    let phi_pv = scale(hh, &add(r0, &mm(r1, &phi_vv)));
    let m = scale(hh, &mm(r1, &g));
    // phi_pb = -m, phi_vb = -g
    let pvv = block(p, LV, LV);
    let pvp = block(p, LV, LP);
    let pvb = block(p, LV, LB);
    let ppp = block(p, LP, LP);
    let ppb = block(p, LP, LB);
    let pbb = block(p, LB, LB);
    let (ppv, pbv, pbp) = (transpose(&pvp), transpose(&pvb), transpose(&ppb));
    // A = Phi P, rows v and p (row b is P's own)
    let a_vv = sub(&mm(&phi_vv, &pvv), &mm(&g, &pbv));
    let a_vp = sub(&mm(&phi_vv, &pvp), &mm(&g, &pbp));
    let a_vb = sub(&mm(&phi_vv, &pvb), &mm(&g, &pbb));
    let a_pv = sub(&add(&mm(&phi_pv, &pvv), &ppv), &mm(&m, &pbv));
    let a_pp = sub(&add(&mm(&phi_pv, &pvp), &ppp), &mm(&m, &pbp));
    let a_pb = sub(&add(&mm(&phi_pv, &pvb), &ppb), &mm(&m, &pbb));
    // P' = A Phi^T (+ Q)
    let q = s_a * s_a;
    let n_vv = add(
        &sub(&mmt(&a_vv, &phi_vv), &mmt(&a_vb, &g)),
        &scale(q, &mmt(&g, &g)),
    );
    let n_vp = add(
        &sub(&add(&mmt(&a_vv, &phi_pv), &a_vp), &mmt(&a_vb, &m)),
        &scale(q, &mmt(&g, &m)),
    );
    let n_pp = add(
        &sub(&add(&mmt(&a_pv, &phi_pv), &a_pp), &mmt(&a_pb, &m)),
        &scale(q, &mmt(&m, &m)),
    );
    put_block(p, LV, LV, &n_vv);
    put_block(p, LV, LP, &n_vp);
    put_block(p, LV, LB, &a_vb);
    put_block(p, LP, LP, &n_pp);
    put_block(p, LP, LB, &a_pb);
    let (qb, qv, qp) = (s_ba * s_ba, s_v * s_v, s_p * s_p);
    for i in 0..3 {
        for l in 0..L {
            p[sym(LB + i, LB + i)][l] = pbb[i][i][l] + qb;
            p[sym(LV + i, LV + i)][l] += qv;
            p[sym(LP + i, LP + i)][l] += qp;
        }
    }
}

/// One scalar measurement of a 3-block of the linear state: `z = h . x[off
/// .. off + 3] + noise`, noise variance `r`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarObs {
    /// Offset of the observed block ([`LV`] or [`LP`]).
    pub off: usize,
    /// The row `h` over the block.
    pub h: [f32; 3],
    /// The innovation before any update of this measurement's batch
    /// (`z - h . x` at the prior mean), or the measurement itself; see
    /// [`kf_update_scalar`].
    pub z: f32,
    /// Noise variance (units of `z` squared).
    pub r: f32,
}

/// The scalar Joseph-form update (see the module docs) of the mean `x` and
/// covariance `p` with the innovation `nu` of the row `h` over block `off`
/// and noise variance `r`. Returns the innovation's log-likelihood and its
/// normalised square `nu^2 / s`; `(-inf, inf)` and no change when the
/// innovation variance is not positive and finite or the log-likelihood is
/// not finite (an innovation beyond f32's range: the update would poison
/// the mean).
#[inline(always)]
pub fn kf_update_scalar(
    x: &mut [f32; NL],
    p: &mut [f32; NSYM],
    off: usize,
    h: [f32; 3],
    nu: f32,
    r: f32,
) -> (f32, f32) {
    let mut c = [0.0f32; NL];
    for (a, ca) in c.iter_mut().enumerate() {
        *ca = p[sym(a, off)] * h[0] + p[sym(a, off + 1)] * h[1] + p[sym(a, off + 2)] * h[2];
    }
    let s = h[0] * c[off] + h[1] * c[off + 1] + h[2] * c[off + 2] + r;
    let inv_s = 1.0 / s;
    let nis = nu * nu * inv_s;
    let ll = -0.5 * (nis + ln_positive(s));
    if !(s > 0.0 && s.is_finite() && ll.is_finite()) {
        return (f32::NEG_INFINITY, f32::INFINITY);
    }
    let k: [f32; NL] = std::array::from_fn(|a| c[a] * inv_s);
    for a in 0..NL {
        x[a] += k[a] * nu;
    }
    for a in 0..NL {
        for b in a..NL {
            let i = sym(a, b);
            p[i] = p[i] - k[a] * c[b] - c[a] * k[b] + s * (k[a] * k[b]);
        }
    }
    (ll, nis)
}

/// Apply a batch of scalar measurements in order, each innovation taken
/// against the mean as updated by the ones before (`nu = z - h . x`).
/// Returns the summed log-likelihood and the summed normalised squares (the
/// NIS of the joint innovation, as sequential updates give it).
#[inline(always)]
pub fn kf_update_batch(x: &mut [f32; NL], p: &mut [f32; NSYM], obs: &[ScalarObs]) -> (f32, f32) {
    let (mut ll, mut nis) = (0.0f32, 0.0f32);
    for o in obs {
        let hx = o.h[0] * x[o.off] + o.h[1] * x[o.off + 1] + o.h[2] * x[o.off + 2];
        let (l, n) = kf_update_scalar(x, p, o.off, o.h, o.z - hx, o.r);
        ll += l;
        nis += n;
    }
    (ll, nis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, SVector};

    type M9 = SMatrix<f64, 9, 9>;

    fn unpack(p: &[f32; NSYM]) -> M9 {
        M9::from_fn(|a, b| f64::from(p[sym(a, b)]))
    }

    fn pack(m: &M9) -> [f32; NSYM] {
        let mut p = [0.0f32; NSYM];
        for a in 0..NL {
            for b in a..NL {
                p[sym(a, b)] = m[(a, b)] as f32;
            }
        }
        p
    }

    fn spd(seed: u64) -> M9 {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a = M9::from_fn(|_, _| next());
        a * a.transpose() * 0.1 + M9::identity() * 0.01
    }

    #[test]
    fn the_packed_index_covers_the_upper_triangle_once() {
        let mut seen = [false; NSYM];
        for a in 0..NL {
            for b in a..NL {
                assert!(!seen[sym(a, b)]);
                seen[sym(a, b)] = true;
                assert_eq!(sym(a, b), sym(b, a));
            }
        }
        assert!(seen.iter().all(|&x| x));
        assert_eq!(sym(0, 0), 0);
        assert_eq!(sym(8, 8), NSYM - 1);
    }

    /// The block formulas against the dense product `Phi P Phi^T + G Q G^T`
    /// in f64, with Phi and the noise map written out independently.
    #[test]
    fn the_prediction_is_phi_p_phi_t_plus_q() {
        let p0 = spd(3);
        let omega = [0.05f32, -0.12, 0.3];
        let q0 = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.2, 1.1);
        let q1 = q0 * nalgebra::UnitQuaternion::from_euler_angles(0.001, 0.002, -0.003);
        let rm = |q: &nalgebra::UnitQuaternion<f64>| {
            let r = q.to_rotation_matrix();
            let m = r.matrix();
            let out: M3 = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)] as f32));
            out
        };
        let (r0, r1) = (rm(&q0), rm(&q1));
        let (dt, s_a, s_ba) = (0.01f32, 0.0063f32, 1e-5f32);
        let mut p = pack(&p0);
        kf_predict_cov(&mut p, omega, &r0, &r1, dt, [s_a, s_ba, 0.0, 0.0]);
        // dense reference
        let h = f64::from(dt);
        let w = nalgebra::Vector3::new(omega[0], omega[1], omega[2]).map(f64::from);
        let wx = w.cross_matrix();
        let i3 = nalgebra::Matrix3::<f64>::identity();
        let m3 = |r: &M3| nalgebra::Matrix3::from_fn(|i, j| f64::from(r[i][j]));
        let (r0m, r1m) = (m3(&r0), m3(&r1));
        let phi_vv = i3 - wx * h + wx * wx * (h * h / 2.0);
        let g = (i3 - wx * (h / 2.0)) * h;
        let mut phi = M9::identity();
        phi.fixed_view_mut::<3, 3>(0, 0).copy_from(&phi_vv);
        phi.fixed_view_mut::<3, 3>(0, 6).copy_from(&(-g));
        phi.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&((r0m + r1m * phi_vv) * (h / 2.0)));
        phi.fixed_view_mut::<3, 3>(3, 6)
            .copy_from(&(-(r1m * g) * (h / 2.0)));
        let mut gn = SMatrix::<f64, 9, 3>::zeros();
        gn.fixed_view_mut::<3, 3>(0, 0).copy_from(&g);
        gn.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(r1m * g * (h / 2.0)));
        let mut want =
            phi * p0 * phi.transpose() + gn * gn.transpose() * f64::from(s_a) * f64::from(s_a);
        for i in 6..9 {
            want[(i, i)] += f64::from(s_ba) * f64::from(s_ba);
        }
        let got = unpack(&p);
        let err = (got - want).abs().max();
        // f32 arithmetic on entries of size ~0.5: a few ulps
        assert!(err < 2e-6, "max |error| {err}");
    }

    /// Scalar updates in sequence equal the joint Kalman update with a
    /// diagonal R (f64 reference), and their log-likelihoods sum to the
    /// joint innovation's `-(nu^T S^-1 nu + ln det S) / 2`.
    #[test]
    fn sequential_scalar_updates_equal_the_joint_update() {
        let p0 = spd(11);
        let x0 = SVector::<f64, 9>::from_fn(|i, _| 0.1 * i as f64 - 0.3);
        let obs = [
            ScalarObs {
                off: LV,
                h: [0.35, 0.35, 0.87],
                z: 0.2,
                r: 3e-3,
            },
            ScalarObs {
                off: LV,
                h: [-0.35, 0.35, 0.87],
                z: -0.1,
                r: 3e-3,
            },
            ScalarObs {
                off: LP,
                h: [0.0, 0.0, 1.0],
                z: 0.7,
                r: 0.05,
            },
        ];
        let mut x: [f32; NL] = std::array::from_fn(|i| x0[i] as f32);
        let x0f = SVector::<f64, 9>::from_fn(|i, _| f64::from(x[i]));
        let mut p = pack(&p0);
        let (ll, nis) = kf_update_batch(&mut x, &mut p, &obs);
        let mut hm = SMatrix::<f64, 3, 9>::zeros();
        let mut rm = nalgebra::Matrix3::<f64>::zeros();
        let mut z = nalgebra::Vector3::<f64>::zeros();
        for (k, o) in obs.iter().enumerate() {
            for j in 0..3 {
                hm[(k, o.off + j)] = f64::from(o.h[j]);
            }
            rm[(k, k)] = f64::from(o.r);
            z[k] = f64::from(o.z);
        }
        let p0r = unpack(&pack(&p0));
        let s = hm * p0r * hm.transpose() + rm;
        let si = s.try_inverse().expect("S invertible");
        let kg = p0r * hm.transpose() * si;
        let nu = z - hm * x0f;
        let xw = x0f + kg * nu;
        let pw = (M9::identity() - kg * hm) * p0r;
        for i in 0..NL {
            assert!((f64::from(x[i]) - xw[i]).abs() < 1e-5, "x[{i}]");
        }
        let perr = (unpack(&p) - pw).abs().max();
        assert!(perr < 1e-5, "P max |error| {perr}");
        let nisw = (nu.transpose() * si * nu)[(0, 0)];
        let llw = -0.5 * (nisw + s.determinant().ln());
        assert!((f64::from(ll) - llw).abs() < 1e-4, "{ll} vs {llw}");
        assert!(
            (f64::from(nis) - nisw).abs() < 1e-4 * nisw.max(1.0),
            "{nis} vs {nisw}"
        );
    }

    #[test]
    fn a_non_positive_innovation_variance_leaves_the_state_and_gives_minus_inf() {
        let mut x = [1.0f32; NL];
        let mut p = [0.0f32; NSYM];
        let ll = kf_update_scalar(&mut x, &mut p, LV, [1.0, 0.0, 0.0], 0.5, 0.0);
        assert_eq!(ll, (f32::NEG_INFINITY, f32::INFINITY));
        assert_eq!(x, [1.0; NL]);
        let ll = kf_update_scalar(&mut x, &mut p, LV, [1.0, 0.0, 0.0], f32::NAN, 1.0);
        assert_eq!(ll.0, f32::NEG_INFINITY);
        // an innovation whose square overflows: no update (a 1e30 m depth)
        p[sym(LV, LV)] = 1.0;
        let ll = kf_update_scalar(&mut x, &mut p, LV, [1.0, 0.0, 0.0], 1e30, 1.0);
        assert_eq!(ll.0, f32::NEG_INFINITY);
        assert_eq!(x, [1.0; NL]);
    }
}

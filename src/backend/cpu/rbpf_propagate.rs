//! Stage `rbpf_propagate` (twin of `shaders/rbpf_propagate.wgsl`): the
//! Rao-Blackwellised filter's prediction, every particle through a batch of
//! IMU samples (Schon, Gustafsson & Nordlund 2005, the marginalised particle
//! filter; the chapter's 5.3.5, (78)-(79)).
//!
//! Per particle and IMU step, in this order:
//! 1. the particle's body rate `omega = omega_imu - b_g + s_g n_g` with the
//!    gyro noise `n_g` drawn (the bootstrap propagation's gyro normals,
//!    [`super::propagate`], streams `PROPAGATE_A` word 3 and `PROPAGATE_B`
//!    words 0-1), `s_g = ImuStep::sigma[1]` (the host scales it);
//! 2. the attitude and the Kalman mean `(v, p)` through the bootstrap's
//!    kinematic step ([`super::propagate`]'s Heun and trapezoid, steps 1-4)
//!    with the specific force `f_imu - b_a` at the Kalman mean of `b_a`, no
//!    accelerometer noise (it is the Kalman filter's process noise);
//! 3. the Kalman covariance through the same step's exact Jacobian
//!    ([`super::kf::kf_predict_cov`]), with the accelerometer noise, the
//!    accelerometer-bias walk and the extra velocity and position walks of
//!    `[process]` as its process noise;
//! 4. the particle's gyro bias's random walk `b_g += s_bg n` (stream
//!    `PROPAGATE_BIAS_A`, words 0-2), `s_bg = ImuStep::sigma[2]`, when
//!    positive.
//!
//! The Kalman filter's noise is `ImuStep::sigma[0]` (accelerometer),
//! `sigma[3]` (accelerometer-bias walk; 0 without the bias state) and
//! `sigma_rw` (extra velocity and position walks).
//!
//! Given the particle's attitude path and drawn rates, steps 2-3 are the
//! exact Kalman prediction of the linear-Gaussian part `v_dot = f - b_a -
//! n_a + R^T g - omega x v`, `p_dot = R v`, `b_a_dot = n_ba`: nothing is
//! linearised (the drawn gyro noise is known to the particle, so `omega x v`
//! is linear in `v`).

use super::kf::{kf_predict_cov, LB, LP, LV, NL, NSYM};
use super::kf_store::{KfChunkMut, KfStore};
use super::propagate::{imu_normals, rot_rows, six_normals, step_kinematics, ImuStep, Kin};
use super::store::{ChunkMut, Particles, State, IBA, IBG, IP, IQ, IV};
use super::{for_each_item, RngKey, CHUNK};
use crate::backend::streams;

/// The stage's constant parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RbpfPropagateParams {
    /// Philox key material.
    pub key: RngKey,
    /// Gravity along +z of NED (m/s^2).
    pub g: f32,
}

/// The Kalman mean `[v, p, b_a]` of a particle state.
#[inline(always)]
pub fn kf_mean(s: &State) -> [f32; NL] {
    std::array::from_fn(|a| match a {
        0..=2 => s[IV + a],
        3..=5 => s[IP + a - LP],
        _ => s[IBA + a - LB],
    })
}

/// Write the Kalman mean back into the particle state.
#[inline(always)]
pub fn put_kf_mean(s: &mut State, x: &[f32; NL]) {
    for k in 0..3 {
        s[IV + k] = x[LV + k];
        s[IP + k] = x[LP + k];
        s[IBA + k] = x[LB + k];
    }
}

/// One particle through the batch (the kernel body of thread `particle`,
/// the order of the module docs).
#[inline]
pub fn rbpf_propagate_particle(
    s: &mut State,
    cov: &mut [f32; NSYM],
    particle: u32,
    steps: &[ImuStep],
    prm: &RbpfPropagateParams,
) {
    let mut r0 = rot_rows([s[IQ], s[IQ + 1], s[IQ + 2], s[IQ + 3]]);
    for st in steps {
        let dt = st.dt;
        if !(dt > 0.0) {
            continue;
        }
        let (na, nb) = imu_normals::<1>(&prm.key, particle, st.step);
        let sg = st.sigma[1];
        let w = [
            st.gyro[0] - s[IBG] + sg * na[3][0],
            st.gyro[1] - s[IBG + 1] + sg * nb[0][0],
            st.gyro[2] - s[IBG + 2] + sg * nb[1][0],
        ];
        let f = [
            st.accel[0] - s[IBA],
            st.accel[1] - s[IBA + 1],
            st.accel[2] - s[IBA + 2],
        ];
        let mut k = Kin {
            v: [s[IV], s[IV + 1], s[IV + 2]],
            p: [s[IP], s[IP + 1], s[IP + 2]],
            q: [s[IQ], s[IQ + 1], s[IQ + 2], s[IQ + 3]],
        };
        let r_start = r0;
        step_kinematics(&mut k, &mut r0, f, w, dt, prm.g);
        for i in 0..3 {
            s[IV + i] = k.v[i];
            s[IP + i] = k.p[i];
        }
        for i in 0..4 {
            s[IQ + i] = k.q[i];
        }
        kf_predict_cov(
            cov,
            w,
            &r_start,
            &r0,
            dt,
            [st.sigma[0], st.sigma[3], st.sigma_rw[0], st.sigma_rw[1]],
        );
        let s_bg = st.sigma[2];
        if s_bg > 0.0 {
            let bias = [streams::PROPAGATE_BIAS_A, streams::PROPAGATE_BIAS_B];
            let (nc, _) = six_normals::<1>(&prm.key, particle, st.step, bias);
            for i in 0..3 {
                s[IBG + i] += s_bg * nc[i][0];
            }
        }
    }
}

fn propagate_chunk(
    c: &mut ChunkMut<'_>,
    k: &mut KfChunkMut<'_>,
    steps: &[ImuStep],
    prm: &RbpfPropagateParams,
) {
    for j in 0..c.len {
        let mut s = c.load(j);
        let mut cov = k.load(j);
        rbpf_propagate_particle(&mut s, &mut cov, (c.start + j) as u32, steps, prm);
        c.store(j, &s);
        k.store(j, &cov);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// [`propagate_chunk`] compiled for AVX2 (the same operations: Rust never
/// fuses a multiply and an add).
unsafe fn propagate_chunk_avx2(
    c: &mut ChunkMut<'_>,
    k: &mut KfChunkMut<'_>,
    steps: &[ImuStep],
    prm: &RbpfPropagateParams,
) {
    propagate_chunk(c, k, steps, prm)
}

/// Stage `rbpf_propagate`: every particle of `p` (16-state store: the
/// Kalman means in the velocity, position and accelerometer-bias slots,
/// the particle's attitude and gyro bias) and its covariance in `kf`
/// through the batch `steps`, in parallel over chunks
/// of [`CHUNK`] (independent of the thread count).
pub fn rbpf_propagate(
    p: &mut Particles,
    kf: &mut KfStore,
    steps: &[ImuStep],
    prm: &RbpfPropagateParams,
) {
    if steps.is_empty() {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    let items: Vec<_> = p
        .chunks_mut(CHUNK)
        .into_iter()
        .zip(kf.chunks_mut(CHUNK))
        .collect();
    for_each_item(items, |(mut c, mut k)| {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { propagate_chunk_avx2(&mut c, &mut k, steps, prm) };
            return;
        }
        propagate_chunk(&mut c, &mut k, steps, prm);
    });
}

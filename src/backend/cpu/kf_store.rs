//! The Rao-Blackwellised filter's per-particle Kalman covariances: the packed
//! upper triangle of each particle's 9x9 covariance of `[v_body, p_ned, b_a]`
//! ([`super::kf`], [`NSYM`] values), structure of arrays like the particle store (one
//! `Vec<f32>` per packed element; the GPU keeps one buffer with stride N).
//! The Kalman means live in the particle store's velocity, position and
//! accelerometer-bias slots ([`super::store`]).

use super::kf::NSYM;
use super::reduce::{segmented_sum, weighted_means_rows};
use super::{for_each_item, CHUNK};
use crate::{Error, Result};

/// Per-particle packed covariances (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct KfStore {
    n: usize,
    c: Vec<Vec<f32>>,
}

/// Mutable views of every element over one chunk of particles.
pub struct KfChunkMut<'a> {
    /// Index of the chunk's first particle.
    pub start: usize,
    /// Number of particles in the chunk.
    pub len: usize,
    /// One slice per packed element, each `len` long.
    pub c: Vec<&'a mut [f32]>,
}

impl KfChunkMut<'_> {
    /// The packed covariance of the chunk's particle `j`.
    #[inline]
    pub fn load(&self, j: usize) -> [f32; NSYM] {
        std::array::from_fn(|e| self.c[e][j])
    }

    /// Write the packed covariance of the chunk's particle `j`.
    #[inline]
    pub fn store(&mut self, j: usize, p: &[f32; NSYM]) {
        for (e, v) in self.c.iter_mut().enumerate() {
            v[j] = p[e];
        }
    }
}

/// The packed weighted mean from the weight sum `wsum` (one segment) and
/// the element means `means()` (computed only for a positive finite sum):
/// zero when the sum is zero or not finite.
pub fn weighted_mean_from(wsum: &[f32], means: impl FnOnce() -> Vec<f32>) -> [f32; NSYM] {
    match wsum.first() {
        Some(&s) if s > 0.0 && s.is_finite() => {
            let m = means();
            std::array::from_fn(|e| m.get(e).copied().unwrap_or(0.0))
        }
        _ => [0.0; NSYM],
    }
}

impl KfStore {
    /// `n` particles, every covariance `p0`.
    pub fn filled(n: usize, p0: &[f32; NSYM]) -> Self {
        KfStore {
            n,
            c: p0.iter().map(|&x| vec![x; n]).collect(),
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Element `e` of every particle's packed covariance.
    pub fn elem(&self, e: usize) -> &[f32] {
        &self.c[e]
    }

    /// The packed covariance of particle `i`.
    pub fn get(&self, i: usize) -> [f32; NSYM] {
        std::array::from_fn(|e| self.c[e][i])
    }

    /// Every packed element of every particle, mutable, element-major.
    pub fn elements_mut(&mut self) -> Vec<&mut [f32]> {
        self.c.iter_mut().map(|v| v.as_mut_slice()).collect()
    }

    /// Mutable views over consecutive chunks of `chunk` particles.
    pub fn chunks_mut(&mut self, chunk: usize) -> Vec<KfChunkMut<'_>> {
        let chunk = chunk.max(1);
        let mut out: Vec<KfChunkMut<'_>> = (0..self.n.div_ceil(chunk))
            .map(|k| KfChunkMut {
                start: k * chunk,
                len: chunk.min(self.n - k * chunk),
                c: Vec::with_capacity(NSYM),
            })
            .collect();
        for comp in self.c.iter_mut() {
            for (k, part) in comp.chunks_mut(chunk).enumerate() {
                out[k].c.push(part);
            }
        }
        out
    }

    /// `dst[j] = src[ancestors[j]]` for every element (the covariance half of
    /// the gather stage, [`super::gather::gather`]).
    pub fn gather(src: &KfStore, ancestors: &[u32], dst: &mut KfStore) -> Result<()> {
        if let Some(a) = ancestors.iter().find(|&&a| a as usize >= src.n) {
            return Err(Error::param(
                "ancestors",
                format!("ancestor {a} of a population of {}", src.n),
            ));
        }
        if dst.n != ancestors.len() {
            *dst = KfStore::filled(ancestors.len(), &[0.0; NSYM]);
        }
        for_each_item(dst.chunks_mut(CHUNK), |mut c| {
            let anc = &ancestors[c.start..c.start + c.len];
            for (e, d) in c.c.iter_mut().enumerate() {
                let s = &src.c[e];
                for (x, &a) in d.iter_mut().zip(anc) {
                    *x = s[a as usize];
                }
            }
        });
        Ok(())
    }

    /// `sum_i w_i P_i / sum_i w_i`, packed, in the GPU's order (the weight
    /// sum by [`segmented_sum`], the element means by
    /// [`weighted_means_rows`]: the twins of the device's reduction,
    /// `gpu::reduce::WeightedMeans`); zero for a zero or non-finite total
    /// weight.
    pub fn weighted_mean(&self, w: &[f32]) -> [f32; NSYM] {
        let wsum = segmented_sum(w, self.n, 1);
        weighted_mean_from(&wsum, || {
            let rows: Vec<&[f32]> = self.c.iter().map(Vec::as_slice).collect();
            weighted_means_rows(w, &wsum, &rows, self.n)
        })
    }

    /// The store as bit patterns, element-major (for snapshots).
    pub fn to_bits(&self) -> Vec<u32> {
        self.c.iter().flatten().map(|v| v.to_bits()).collect()
    }

    /// A store of `n` particles from [`KfStore::to_bits`].
    pub fn from_bits(n: usize, bits: &[u32]) -> Result<Self> {
        if bits.len() != NSYM * n {
            return Err(Error::param(
                "snapshot",
                format!(
                    "Kalman covariances hold {} values; expected {NSYM} x {n}",
                    bits.len()
                ),
            ));
        }
        let c = (0..NSYM)
            .map(|e| {
                bits[e * n..(e + 1) * n]
                    .iter()
                    .map(|&u| f32::from_bits(u))
                    .collect()
            })
            .collect();
        Ok(KfStore { n, c })
    }
}

//! A measurement of the Rao-Blackwellised filter's linear part as
//! `shaders/rbpf_update.wgsl` reads it: scalar rows ([`RbpfRows`], DVL,
//! fix, depth) or a pseudo-range epoch ([`RbpfPseudoranges`], linearised
//! per particle in the kernel), from the host's
//! [`crate::backend::cpu::rbpf_update::RbpfObs`].

use bytemuck::{Pod, Zeroable};

use crate::backend::cpu::kf::{ScalarObs, LP, LV};
use crate::backend::cpu::rbpf_update::{PseudorangeRows, RbpfObs};
use crate::{Error, Result};

/// Most scalar rows in one measurement the kernel takes (the DVL's four).
pub const MAX_ROWS: usize = 4;
/// Most satellites in one pseudo-range epoch the kernel takes (as the
/// bootstrap's `weight_pseudorange`).
pub const MAX_SATS: usize = 12;

/// One filter's measurement of the linear part as `rbpf_update.wgsl`
/// reads it (`RbpfRows`, 112 bytes): `n_rows` scalar rows, row `r` over the
/// 3-block at `off[r]` ([`LV`] or [`LP`]), `rows[r] = [h (3), z]`, noise
/// variance `r[r]` (units of `z` squared).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RbpfRows {
    /// Rows used.
    pub n_rows: u32,
    /// Padding.
    pub pad: [u32; 3],
    /// Block offset of each row.
    pub off: [u32; 4],
    /// `[h_x, h_y, h_z, z]` of each row.
    pub rows: [[f32; 4]; 4],
    /// Noise variance of each row.
    pub r: [f32; 4],
}

impl RbpfRows {
    /// The rows `rows`; an error for more than [`MAX_ROWS`] rows or a row
    /// over another block than the velocity's or the position's.
    pub fn from_rows(rows: &[ScalarObs]) -> Result<RbpfRows> {
        if rows.len() > MAX_ROWS {
            return Err(Error::param(
                "measurement",
                format!(
                    "{} rows; the GPU kernel takes at most {MAX_ROWS}",
                    rows.len()
                ),
            ));
        }
        let mut out = RbpfRows::zeroed();
        out.n_rows = rows.len() as u32;
        for (k, o) in rows.iter().enumerate() {
            if o.off != LV && o.off != LP {
                return Err(Error::param(
                    "measurement",
                    format!("row over block {}; need {LV} or {LP}", o.off),
                ));
            }
            out.off[k] = o.off as u32;
            out.rows[k] = [o.h[0], o.h[1], o.h[2], o.z];
            out.r[k] = o.r;
        }
        Ok(out)
    }
}

/// One filter's pseudo-range epoch as `rbpf_update.wgsl` reads it
/// (`RbpfPseudoranges`, 1104 bytes; [`PseudorangeRows`]'s fields): satellite
/// `s` at `sats[2 s] = [los (3), 1 / r0]` and `sats[2 s + 1] = [p_ref (3),
/// pr - r0]` (m, NED), the Helmert contrasts `u[k][s]` at `helmert[k *
/// MAX_SATS + s]`, their rows over the position `rows[k] = [h (3), 0]`,
/// the pseudo-range variance `var` (m^2).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RbpfPseudoranges {
    /// Satellites used.
    pub n_sats: u32,
    /// Pseudo-range variance (m^2).
    pub var: f32,
    /// Padding.
    pub pad: [u32; 2],
    /// Two words of four per satellite (see the type's docs).
    pub sats: [[f32; 4]; 2 * MAX_SATS],
    /// The Helmert rows over the position, `[h (3), 0]`.
    pub rows: [[f32; 4]; MAX_SATS - 1],
    /// The Helmert contrasts, row-major `MAX_SATS - 1` x `MAX_SATS`.
    pub helmert: [f32; (MAX_SATS - 1) * MAX_SATS],
}

impl RbpfPseudoranges {
    /// The epoch `pr`, or `None` when it has more than [`MAX_SATS`]
    /// satellites (the host then updates the population) or rows that do
    /// not match its satellites.
    pub fn from_rows(pr: &PseudorangeRows) -> Option<RbpfPseudoranges> {
        let n = pr.sats.len();
        let consistent = pr.helmert.len() == n.saturating_sub(1)
            && pr.rows.len() == pr.helmert.len()
            && pr.helmert.iter().all(|u| u.len() == n);
        if n > MAX_SATS || !consistent {
            return None;
        }
        let mut out = RbpfPseudoranges::zeroed();
        out.n_sats = n as u32;
        out.var = pr.var;
        for (s, sat) in pr.sats.iter().enumerate() {
            let (l, r) = (sat.los_unit, sat.ref_pos);
            out.sats[2 * s] = [l[0], l[1], l[2], sat.inv_ref_range];
            out.sats[2 * s + 1] = [r[0], r[1], r[2], sat.reduced_pr];
        }
        for (k, (u, h)) in pr.helmert.iter().zip(&pr.rows).enumerate() {
            out.rows[k] = [h[0], h[1], h[2], 0.0];
            out.helmert[k * MAX_SATS..k * MAX_SATS + n].copy_from_slice(u);
        }
        Some(out)
    }
}

/// A measurement of the linear part in the kernel's form.
#[derive(Debug, Clone, PartialEq)]
pub enum RbpfMeasurement {
    /// Scalar rows.
    Rows(RbpfRows),
    /// A pseudo-range epoch.
    Pseudoranges(Box<RbpfPseudoranges>),
}

impl RbpfMeasurement {
    /// `obs` in the kernel's form: `Ok(None)` for a pseudo-range epoch the
    /// kernel cannot hold (more than [`MAX_SATS`] satellites), an error for
    /// rows it refuses ([`RbpfRows::from_rows`]).
    pub fn from_obs(obs: &RbpfObs) -> Result<Option<RbpfMeasurement>> {
        Ok(match obs {
            RbpfObs::Rows(r) => Some(RbpfMeasurement::Rows(RbpfRows::from_rows(r)?)),
            RbpfObs::Pseudoranges(pr) => {
                RbpfPseudoranges::from_rows(pr).map(|p| RbpfMeasurement::Pseudoranges(Box::new(p)))
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rows_struct_has_the_wgsl_size_and_refuses_what_it_cannot_hold() {
        assert_eq!(std::mem::size_of::<RbpfRows>(), 112);
        let row = ScalarObs {
            off: LP,
            h: [0.0, 0.0, 1.0],
            z: 2.5,
            r: 0.04,
        };
        let r = RbpfRows::from_rows(&[row]).expect("one row");
        assert_eq!(
            (r.n_rows, r.off[0], r.rows[0], r.r[0]),
            (1, 3, [0.0, 0.0, 1.0, 2.5], 0.04)
        );
        assert!(RbpfRows::from_rows(&[row; 5]).is_err());
    }

    #[test]
    fn the_pseudorange_struct_has_the_wgsl_size() {
        assert_eq!(std::mem::size_of::<RbpfPseudoranges>(), 1104);
    }
}

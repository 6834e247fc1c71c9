//! [`KernelClock`]: per-kernel wall times for `auvnav bench` when the
//! adapter's timestamps are not used ("submission" timing): with the clock
//! on, [`super::GpuContext::dispatch`] submits what was recorded before a
//! dispatch and waits (untimed), then records the dispatch alone, submits
//! it, waits for the device, and adds that wall time to the kernel's label
//! (`file::entry`). Each figure therefore holds one submission and one
//! device wait besides the kernel itself; the order of the work and every
//! result are unchanged (queue writes between dispatches are applied at
//! the next submission, as before). Off, the dispatch path pays one atomic
//! load.

use std::collections::BTreeMap;
use std::time::Duration;

/// Accumulated wall time and dispatch count per kernel label.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KernelClock {
    /// `file::entry` -> (total wall time, dispatches).
    pub kernels: BTreeMap<String, (Duration, u64)>,
}

impl KernelClock {
    /// Adds one dispatch of `label` that took `d`.
    pub fn add(&mut self, label: &str, d: Duration) {
        let e = self
            .kernels
            .entry(label.to_string())
            .or_insert((Duration::ZERO, 0));
        e.0 += d;
        e.1 += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accumulates_per_label() {
        let mut c = KernelClock::default();
        c.add("weight::weight_dvl", Duration::from_micros(3));
        c.add("weight::weight_dvl", Duration::from_micros(4));
        c.add("scan::scan_block", Duration::from_micros(1));
        assert_eq!(
            c.kernels["weight::weight_dvl"],
            (Duration::from_micros(7), 2)
        );
        assert_eq!(c.kernels.len(), 2);
    }
}

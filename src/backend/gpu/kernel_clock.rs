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

/// One kernel's accumulated figures.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelTime {
    /// Total wall time.
    pub time: Duration,
    /// Dispatches.
    pub calls: u64,
    /// Workgroups over all dispatches (a reduction's upper passes have
    /// `1 / WG` of the first pass's).
    pub workgroups: u64,
}

/// Accumulated figures per kernel label.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KernelClock {
    /// `file::entry` -> its figures.
    pub kernels: BTreeMap<String, KernelTime>,
}

impl KernelClock {
    /// Adds one dispatch of `label` over `workgroups` workgroups that took
    /// `d`.
    pub fn add(&mut self, label: &str, d: Duration, workgroups: u32) {
        let e = self.kernels.entry(label.to_string()).or_default();
        e.time += d;
        e.calls += 1;
        e.workgroups += u64::from(workgroups);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accumulates_per_label() {
        let mut c = KernelClock::default();
        c.add("weight::weight_dvl", Duration::from_micros(3), 4);
        c.add("weight::weight_dvl", Duration::from_micros(4), 4);
        c.add("scan::scan_block", Duration::from_micros(1), 1);
        assert_eq!(
            c.kernels["weight::weight_dvl"],
            KernelTime {
                time: Duration::from_micros(7),
                calls: 2,
                workgroups: 8
            }
        );
        assert_eq!(c.kernels.len(), 2);
    }
}

//! What moves between the host and a device-resident population: the
//! words and round trips counted ([`Traffic`]) and where the freshest copy
//! of a store is (`Mirror`), for [`super::rbpf_stages::DeviceStages`].

use crate::backend::gpu::context::{GpuBuffer, GpuContext, Recorder};
use crate::Result;

/// Words (f32 or u32) moved between host and device by a [`super::rbpf_stages::DeviceStages`],
/// and the round trips it waited for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Words uploaded (host to device).
    pub words_up: u64,
    /// Words read back (device to host).
    pub words_down: u64,
    /// Read-backs (each one submission and one wait).
    pub round_trips: u64,
}

impl Traffic {
    /// Uploads `data` into `buf` from word 0 (no wait), counted.
    pub(super) fn write<T: bytemuck::Pod>(
        &mut self,
        ctx: &GpuContext,
        buf: &GpuBuffer,
        data: &[T],
    ) -> Result<()> {
        self.words_up += (std::mem::size_of_val(data) / 4) as u64;
        ctx.write(buf, 0, data)
    }

    /// Submits `rec` and reads `words` words of `buf` back (one round
    /// trip), counted.
    pub(super) fn read<T: bytemuck::Pod>(
        &mut self,
        ctx: &GpuContext,
        rec: Recorder,
        buf: &GpuBuffer,
        words: usize,
    ) -> Result<Vec<T>> {
        self.words_down += words as u64;
        self.round_trips += 1;
        ctx.submit_and_read(rec, buf, 0, words as u64)
    }
}

/// Where the freshest copy of one store is (see the module docs).
#[derive(Debug, Clone, Copy)]
pub(super) struct Mirror {
    /// The host's copy equals the device's or is newer.
    pub(super) host_current: bool,
    /// The host's copy is newer than the device's.
    pub(super) host_newer: bool,
}

impl Mirror {
    /// The host's copy is the filter's (at construction and after a
    /// restore): the device gets it before its first stage.
    pub(super) const HOST: Mirror = Mirror {
        host_current: true,
        host_newer: true,
    };

    /// A device stage changed the store.
    pub(super) fn device_wrote(&mut self) {
        self.host_current = false;
        self.host_newer = false;
    }
}

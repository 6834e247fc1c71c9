// Stage `rbpf_update`: every particle's Kalman filter updated with one
// measurement of the linear part (DVL beams, a GPS fix, a depth: scalar
// rows applied in order, Joseph form, shared/kf.wgsl) and the innovations'
// log-likelihood added to the particle's log-weight (Schon, Gustafsson &
// Nordlund 2005; the chapter's (79)).
// Twin: src/backend/cpu/rbpf_update.rs (rbpf_update_particle), operation
// for operation: the Kalman mean read from the state's velocity, position
// and accelerometer-bias slots, kf_update_batch over the rows, a NaN
// log-likelihood taken as (-inf, inf), the mean written back. The summed
// NIS is written to `nis` (the gate's, rbpf_update::rbpf_min_nis); with
// params.n_iter = 1 (a dry run) only it, the particle left unchanged.
//
// Bindings: params (0), obs (1, one RbpfRows per filter), state (2),
// cov (3, element e of particle g at e * stride + g), logw (4), nis (5).
//#import layout
//#import rng
//#import state
//#import kf

// A measurement of the linear part for one filter (gpu::rbpf::RbpfRows,
// 112 bytes): n_rows scalar rows, row r over the block at off[r] (0 body
// velocity, 3 position), rows[r] = (h.xyz, z), noise variance r[r].
struct RbpfRows {
    n_rows: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
    off: vec4<u32>,
    rows: array<vec4<f32>, 4>,
    r: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> obs: array<RbpfRows>;
@group(0) @binding(2) var<storage, read_write> state: array<f32>;
@group(0) @binding(3) var<storage, read_write> cov: array<f32>;
@group(0) @binding(4) var<storage, read_write> logw: array<f32>;
@group(0) @binding(5) var<storage, read_write> nis_out: array<f32>;

// State slots of the Kalman mean [v, p, b_a] (rbpf_propagate::kf_mean).
fn slot(a: u32) -> u32 {
    if a < 3u {
        return IV + a;
    }
    if a < 6u {
        return IP + a - 3u;
    }
    return IBA + a - 6u;
}

@compute @workgroup_size(WG)
fn rbpf_update(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let f = g / n;
    let s = params.stride;
    var x: array<f32, 9>;
    for (var a = 0u; a < NL; a++) {
        x[a] = state[slot(a) * s + g];
    }
    var pc: array<f32, 45>;
    for (var e = 0u; e < NSYM; e++) {
        pc[e] = cov[e * s + g];
    }
    var ll = 0.0;
    var nis = 0.0;
    let rows = min(obs[f].n_rows, 4u);
    for (var r = 0u; r < rows; r++) {
        let row = obs[f].rows[r];
        let res = kf_update_row(&x, &pc, obs[f].off[r], row.xyz, row.w, obs[f].r[r]);
        ll += res.x;
        nis += res.y;
    }
    if is_nan_bits(ll) {
        ll = kf_neg_inf();
        nis = kf_pos_inf();
    }
    nis_out[g] = nis;
    if params.n_iter == 1u {
        return;
    }
    for (var a = 0u; a < NL; a++) {
        state[slot(a) * s + g] = x[a];
    }
    for (var e = 0u; e < NSYM; e++) {
        cov[e * s + g] = pc[e];
    }
    logw[g] = logw[g] + ll;
}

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
// rbpf_update_pseudoranges: a pseudo-range epoch instead of rows, each
// particle's rows built at its own Kalman mean position before the update
// (rbpf_update::pseudorange_scalar_rows: the satellites' linearised
// residuals (27) at that position combined by the Helmert contrasts,
// z_k = sum_s u_ks r_s + h_k . p), then the same sequential update.
//
// Bindings: params (0), obs (1, one RbpfRows per filter; rbpf_update),
// state (2), cov (3, element e of particle g at e * stride + g), logw (4),
// nis (5), prs (6, one RbpfPseudoranges per filter;
// rbpf_update_pseudoranges).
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

// A pseudo-range epoch for one filter (gpu::rbpf_measurement::
// RbpfPseudoranges, 1104 bytes): satellite s at sats[2 s] = (los, 1 / r0)
// and sats[2 s + 1] = (p_ref, pr - r0), the Helmert contrasts u[k][s] at
// helmert[k * 12 + s], their rows over the position rows[k].xyz.
struct RbpfPseudoranges {
    n_sats: u32,
    var_m2: f32,
    pad0: u32,
    pad1: u32,
    sats: array<vec4<f32>, 24>,
    rows: array<vec4<f32>, 11>,
    helmert: array<f32, 132>,
}

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> obs: array<RbpfRows>;
@group(0) @binding(2) var<storage, read_write> state: array<f32>;
@group(0) @binding(3) var<storage, read_write> cov: array<f32>;
@group(0) @binding(4) var<storage, read_write> logw: array<f32>;
@group(0) @binding(5) var<storage, read_write> nis_out: array<f32>;
@group(0) @binding(6) var<storage, read> prs: array<RbpfPseudoranges>;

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

// The Kalman mean and covariance of particle g.
fn load_particle(g: u32, x: ptr<function, array<f32, 9>>, pc: ptr<function, array<f32, 45>>) {
    let s = params.stride;
    for (var a = 0u; a < NL; a++) {
        (*x)[a] = state[slot(a) * s + g];
    }
    for (var e = 0u; e < NSYM; e++) {
        (*pc)[e] = cov[e * s + g];
    }
}

// The update's end for particle g: a NaN log-likelihood taken as (-inf,
// inf), the NIS written, and unless a dry run the mean, the covariance and
// the log-weight.
fn finish_particle(g: u32, x: ptr<function, array<f32, 9>>, pc: ptr<function, array<f32, 45>>, ll_in: f32, nis_in: f32) {
    var ll = ll_in;
    var nis = nis_in;
    if is_nan_bits(ll) {
        ll = kf_neg_inf();
        nis = kf_pos_inf();
    }
    nis_out[g] = nis;
    if params.n_iter == 1u {
        return;
    }
    let s = params.stride;
    for (var a = 0u; a < NL; a++) {
        state[slot(a) * s + g] = (*x)[a];
    }
    for (var e = 0u; e < NSYM; e++) {
        cov[e * s + g] = (*pc)[e];
    }
    logw[g] = logw[g] + ll;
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
    var x: array<f32, 9>;
    var pc: array<f32, 45>;
    load_particle(g, &x, &pc);
    var ll = 0.0;
    var nis = 0.0;
    let rows = min(obs[f].n_rows, 4u);
    for (var r = 0u; r < rows; r++) {
        let row = obs[f].rows[r];
        let res = kf_update_row(&x, &pc, obs[f].off[r], row.xyz, row.w, obs[f].r[r]);
        ll += res.x;
        nis += res.y;
    }
    finish_particle(g, &x, &pc, ll, nis);
}

// PseudorangeLinearisation::residual at position p (clock 0): the reduced
// pseudo-range minus the linearised range (27) of satellite s.
fn pr_residual(m: ptr<function, RbpfPseudoranges>, s: u32, p: vec3<f32>) -> f32 {
    let l = (*m).sats[2u * s];
    let rp = (*m).sats[2u * s + 1u];
    let d = p - rp.xyz;
    let a = l.x * d.x + l.y * d.y + l.z * d.z;
    let dd = d.x * d.x + d.y * d.y + d.z * d.z;
    let h = a + (dd - a * a) * l.w * 0.5 + 0.0;
    return rp.w - h;
}

@compute @workgroup_size(WG)
fn rbpf_update_pseudoranges(@builtin(workgroup_id) wid: vec3<u32>,
                            @builtin(num_workgroups) nwg: vec3<u32>,
                            @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    var m = prs[g / n];
    var x: array<f32, 9>;
    var pc: array<f32, 45>;
    load_particle(g, &x, &pc);
    let n_sats = min(m.n_sats, 12u);
    let p = vec3<f32>(x[LP], x[LP + 1u], x[LP + 2u]);
    var res: array<f32, 12>;
    for (var s = 0u; s < n_sats; s++) {
        res[s] = pr_residual(&m, s, p);
    }
    // pseudorange_scalar_rows: every row's z at the mean before the update
    var z: array<f32, 11>;
    let n_rows = max(n_sats, 1u) - 1u;
    for (var k = 0u; k < n_rows; k++) {
        var nu = 0.0;
        for (var s = 0u; s < n_sats; s++) {
            nu += m.helmert[k * 12u + s] * res[s];
        }
        let h = m.rows[k].xyz;
        let hx = h.x * p.x + h.y * p.y + h.z * p.z;
        z[k] = nu + hx;
    }
    var ll = 0.0;
    var nis = 0.0;
    for (var k = 0u; k < n_rows; k++) {
        let r = kf_update_row(&x, &pc, LP, m.rows[k].xyz, z[k], m.var_m2);
        ll += r.x;
        nis += r.y;
    }
    finish_particle(g, &x, &pc, ll, nis);
}

// Stage `rbpf_kernel`: the Liu-West kernel move of the Rao-Blackwellised
// filter's particle part after a resampling (Liu & West 2001; the
// regularisation (74) shrunk so that it keeps the population's mean and
// covariance): each particle's error about the weighted mean over the d
// moved components (the attitude as the body-frame rotation vector
// 2 vec(q_m^-1 (x) q_i), then, with d = 6, the gyro bias) becomes
// a e + h L eps, and the particle is put back at the mean plus it.
// Twin: src/backend/cpu/rbpf_kernel.rs (rbpf_kernel, rbpf_kernel_particle),
// operation for operation: the normals of Philox counters (particle, step,
// JITTER) and, for d > 4, (particle, step, JITTER + 1); the Kalman parts
// are not moved.
//
// Bindings: params (0; rng.step the step value), moves (1, one RbpfMove
// per filter), state (2, 16 components rows `stride` apart).
//#import layout
//#import rng
//#import streams
//#import attitude
//#import moves
//#import state
//#import kinematics

// One filter's kernel (gpu::rbpf::RbpfMove, 192 bytes): d moved
// components, shrink a = sqrt(1 - h^2), the weighted mean attitude (scalar
// first) and gyro bias, h L row-major 6 x 6.
struct RbpfMove {
    d: u32,
    shrink: f32,
    pad0: u32,
    pad1: u32,
    q_mean: vec4<f32>,
    bg_mean: vec4<f32>,
    l: array<f32, 36>,
}

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> moves: array<RbpfMove>;
@group(0) @binding(2) var<storage, read_write> state: array<f32>;

// rbpf_kernel::exp_small: exp(theta) to third order, scalar first.
fn rbpf_exp_small(th: vec3<f32>) -> vec4<f32> {
    let th2 = th.x * th.x + th.y * th.y + th.z * th.z;
    let hs = 0.5 * (1.0 - th2 * (1.0 / 24.0));
    return vec4<f32>(1.0 - th2 * 0.125, th.x * hs, th.y * hs, th.z * hs);
}

@compute @workgroup_size(WG)
fn rbpf_kernel(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let f = g / n;
    let particle = g % n;
    let key = segment_key(params, f);
    let s = params.stride;
    let k = moves[f];
    let d = min(k.d, 6u);
    let a = normals4(key, particle, params.rng.step, STREAM_JITTER);
    var b = vec4<f32>(0.0, 0.0, 0.0, 0.0);
    if d > 4u {
        b = normals4(key, particle, params.rng.step, STREAM_JITTER + 1u);
    }
    var z = array<f32, 8>(a.x, a.y, a.z, a.w, b.x, b.y, b.z, b.w);
    let q = vec4<f32>(state[IQ * s + g], state[(IQ + 1u) * s + g], state[(IQ + 2u) * s + g], state[(IQ + 3u) * s + g]);
    let bg = vec3<f32>(state[IBG * s + g], state[(IBG + 1u) * s + g], state[(IBG + 2u) * s + g]);
    let dq = quat_conj_mul(k.q_mean, q);
    let sg = select(2.0, -2.0, dq.x < 0.0);
    var e = array<f32, 6>(sg * dq.y, sg * dq.z, sg * dq.w, bg.x - k.bg_mean.x, bg.y - k.bg_mean.y, bg.z - k.bg_mean.z);
    var l = k.l;
    var out = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var r = 0u; r < d; r++) {
        var acc = k.shrink * e[r];
        for (var c = 0u; c <= r; c++) {
            acc += l[r * 6u + c] * z[c];
        }
        out[r] = acc;
    }
    let q1 = quat_unit(quat_mul4(k.q_mean, rbpf_exp_small(vec3<f32>(out[0], out[1], out[2]))));
    state[IQ * s + g] = q1.x;
    state[(IQ + 1u) * s + g] = q1.y;
    state[(IQ + 2u) * s + g] = q1.z;
    state[(IQ + 3u) * s + g] = q1.w;
    if d == 6u {
        state[IBG * s + g] = k.bg_mean.x + out[3];
        state[(IBG + 1u) * s + g] = k.bg_mean.y + out[4];
        state[(IBG + 2u) * s + g] = k.bg_mean.z + out[5];
    }
}

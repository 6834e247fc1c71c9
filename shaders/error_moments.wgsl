// The per-particle rows of the weighted moments in the error space (the
// estimate's and the Liu-West kernel's moments, computed where the
// population lives): the state with its quaternion sign-aligned to the
// reference particle's, whose weighted means reduce.wgsl's moments_mean
// takes; then each particle's error vector about that mean, whose weighted
// covariance about zero moments_cov takes.
// Twin: src/backend/cpu/error_moments.rs (align_quaternions, error_rows,
// normalized_mean), operation for operation.
//
// Dims run over segments x particles (elementwise); components = nx (10 or
// 16), the error rows n_err = nx - 1 (9 or 15); stride = segments * N.
// Bindings: state (1, nx rows), reference (2, one particle index per
// segment, written by the host), means (3, the aligned rows' means at
// c * segments + seg; error_rows only), rows (4, written: the aligned
// rows, or the n_err error rows).
//#import layout
//#import rng
//#import streams
//#import attitude
//#import state
//#import moves

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> state: array<f32>;
@group(0) @binding(2) var<storage, read> reference: array<u32>;
@group(0) @binding(3) var<storage, read> means: array<f32>;
@group(0) @binding(4) var<storage, read_write> rows: array<f32>;

// The quaternion of element g of the state (scalar first).
fn em_quat(g: u32) -> vec4<f32> {
    let s = params.stride;
    return vec4<f32>(state[IQ * s + g], state[(IQ + 1u) * s + g], state[(IQ + 2u) * s + g], state[(IQ + 3u) * s + g]);
}

// The quaternion of segment seg's reference particle.
fn em_reference(seg: u32) -> vec4<f32> {
    return em_quat(seg * params.dims.seg_len + reference[seg]);
}

@compute @workgroup_size(WG)
fn align_quaternions(@builtin(workgroup_id) wid: vec3<u32>,
                     @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let s = params.stride;
    let r = em_reference(g / n);
    let q = em_quat(g);
    let dot = r.x * q.x + r.y * q.y + r.z * q.z + r.w * q.w;
    let sg = select(1.0, -1.0, dot < 0.0);
    for (var c = 0u; c < params.components; c++) {
        var v = state[c * s + g];
        if c >= IQ && c < IQ + 4u {
            v = sg * v;
        }
        rows[c * s + g] = v;
    }
}

@compute @workgroup_size(WG)
fn error_rows(@builtin(workgroup_id) wid: vec3<u32>,
              @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    let n = params.dims.seg_len;
    let segs = params.dims.segments;
    if g >= n * segs {
        return;
    }
    let s = params.stride;
    let seg = g / n;
    let nx = params.components;
    let n_err = nx - 1u;
    // normalized_mean
    var m: array<f32, 16>;
    for (var c = 0u; c < nx; c++) {
        m[c] = means[c * segs + seg];
    }
    let qn = sqrt(m[IQ] * m[IQ] + m[IQ + 1u] * m[IQ + 1u] + m[IQ + 2u] * m[IQ + 2u] + m[IQ + 3u] * m[IQ + 3u]);
    var qm: vec4<f32>;
    if qn > 0.0 && is_finite_bits(qn) {
        qm = vec4<f32>(m[IQ] / qn, m[IQ + 1u] / qn, m[IQ + 2u] / qn, m[IQ + 3u] / qn);
    } else {
        qm = em_reference(seg);
    }
    var e: array<f32, 15>;
    for (var k = 0u; k < 6u; k++) {
        e[k] = state[(IV + k) * s + g] - m[IV + k];
    }
    let d = quat_conj_mul(qm, em_quat(g));
    let sgn = select(2.0, -2.0, d.x < 0.0);
    e[6] = sgn * d.y;
    e[7] = sgn * d.z;
    e[8] = sgn * d.w;
    if n_err == 15u {
        for (var k = 0u; k < 3u; k++) {
            e[9u + k] = state[(IBG + k) * s + g] - m[IBG + k];
            e[12u + k] = state[(IBA + k) * s + g] - m[IBA + k];
        }
    }
    for (var a = 0u; a < n_err; a++) {
        rows[a * s + g] = e[a];
    }
}

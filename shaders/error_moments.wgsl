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
    for (var c = 0u; c < IQ; c++) {
        rows[c * s + g] = state[c * s + g];
    }
    rows[IQ * s + g] = sg * q.x;
    rows[(IQ + 1u) * s + g] = sg * q.y;
    rows[(IQ + 2u) * s + g] = sg * q.z;
    rows[(IQ + 3u) * s + g] = sg * q.w;
    for (var c = IQ + 4u; c < params.components; c++) {
        rows[c * s + g] = state[c * s + g];
    }
}

// The mean of component c of segment seg (the aligned rows' means).
fn em_mean(c: u32, seg: u32) -> f32 {
    return means[c * params.dims.segments + seg];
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
    // normalized_mean's quaternion
    let m = vec4<f32>(em_mean(IQ, seg), em_mean(IQ + 1u, seg), em_mean(IQ + 2u, seg), em_mean(IQ + 3u, seg));
    let qn = sqrt(m.x * m.x + m.y * m.y + m.z * m.z + m.w * m.w);
    var qm: vec4<f32>;
    if qn > 0.0 && is_finite_bits(qn) {
        qm = vec4<f32>(m.x / qn, m.y / qn, m.z / qn, m.w / qn);
    } else {
        qm = em_reference(seg);
    }
    // error_vector: velocity and position, attitude, then the biases
    for (var k = 0u; k < 6u; k++) {
        rows[k * s + g] = state[(IV + k) * s + g] - em_mean(IV + k, seg);
    }
    let d = quat_conj_mul(qm, em_quat(g));
    let sgn = select(2.0, -2.0, d.x < 0.0);
    rows[6u * s + g] = sgn * d.y;
    rows[7u * s + g] = sgn * d.z;
    rows[8u * s + g] = sgn * d.w;
    if params.components == 16u {
        for (var k = 0u; k < 3u; k++) {
            rows[(9u + k) * s + g] = state[(IBG + k) * s + g] - em_mean(IBG + k, seg);
            rows[(12u + k) * s + g] = state[(IBA + k) * s + g] - em_mean(IBA + k, seg);
        }
    }
}

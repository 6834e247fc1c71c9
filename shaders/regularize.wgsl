// Stage `regularize`: the regularisation kernel (74) of each filter built on
// the device from its weighted moments, one invocation per filter, no
// read-back. Twin: backend::cpu::regularize::kernel_from_moments (same
// operations in the same order; the module docs give the construction:
// mean state with its quaternion normalised, S = J C J^T in the error
// space, K = h^2 S + diag(floor^2), its lower Cholesky factor or, where a
// pivot is not positive, the square roots of the diagonal).
//
// Dims run over filters (seg_len 1, `segments` filters). Params:
// components = nx (10 or 16), scalar = h^2, ess_frac = the Liu-West
// shrinkage written into the kernel, n_iter = mode (0: the regularisation
// kernel, no pin; 1: MAPR's kernel, pin and beta copied from the filter's
// template).
// Bindings: means (1, component c of filter b at c * B + b), cov (2, pair q
// at q * B + b), pins (3, a MoveKernel per filter, host-written: pin,
// pin_a..d, beta), floor_sq (4, 15 f32), kernels (5, a MoveKernel per
// filter, written).
//#import layout

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> means: array<f32>;
@group(0) @binding(2) var<storage, read> cov: array<f32>;
@group(0) @binding(3) var<storage, read> pins: array<MoveKernel>;
@group(0) @binding(4) var<storage, read> floor_sq: array<f32>;
@group(0) @binding(5) var<storage, read_write> kernels: array<MoveKernel>;

@compute @workgroup_size(WG)
fn kernel_from_moments(@builtin(workgroup_id) wid: vec3<u32>,
                       @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) lid: u32) {
    let b = group_index(wid, nwg) * WG + lid;
    let segs = params.dims.segments;
    if b >= segs {
        return;
    }
    let nx = params.components;
    var n_err = 9u;
    if nx == 16u {
        n_err = 15u;
    }
    var c: array<array<f32, 16>, 16>;
    var q = 0u;
    for (var a = 0u; a < nx; a++) {
        for (var e = a; e < nx; e++) {
            let v = cov[q * segs + b];
            c[a][e] = v;
            c[e][a] = v;
            q++;
        }
    }
    var mean: array<f32, 16>;
    for (var k = 0u; k < nx; k++) {
        mean[k] = means[k * segs + b];
    }
    let qq = mean[6] * mean[6] + mean[7] * mean[7] + mean[8] * mean[8] + mean[9] * mean[9];
    let qn = sqrt(qq);
    if qn > 0.0 && is_finite_bits(qn) {
        for (var k = 6u; k < 10u; k++) {
            mean[k] = mean[k] / qn;
        }
    } else {
        mean[6] = 1.0;
        mean[7] = 0.0;
        mean[8] = 0.0;
        mean[9] = 0.0;
    }
    var j: array<array<f32, 16>, 15>;
    for (var r = 0u; r < 6u; r++) {
        j[r][r] = 1.0;
    }
    let a0 = mean[6];
    let a1 = mean[7];
    let a2 = mean[8];
    let a3 = mean[9];
    var m = array<vec4<f32>, 3>(
        vec4<f32>(-a1, a0, a3, -a2),
        vec4<f32>(-a2, -a3, a0, a1),
        vec4<f32>(-a3, a2, -a1, a0),
    );
    for (var r = 0u; r < 3u; r++) {
        for (var k = 0u; k < 4u; k++) {
            j[6u + r][6u + k] = 2.0 * m[r][k];
        }
    }
    if n_err == 15u {
        for (var r = 0u; r < 6u; r++) {
            j[9u + r][10u + r] = 1.0;
        }
    }
    var t: array<array<f32, 16>, 15>;
    for (var r = 0u; r < n_err; r++) {
        for (var e = 0u; e < nx; e++) {
            var acc = 0.0;
            for (var a = 0u; a < nx; a++) {
                acc = acc + j[r][a] * c[a][e];
            }
            t[r][e] = acc;
        }
    }
    var kk: array<array<f32, 15>, 15>;
    for (var r = 0u; r < n_err; r++) {
        for (var u = 0u; u < n_err; u++) {
            var acc = 0.0;
            for (var e = 0u; e < nx; e++) {
                acc = acc + t[r][e] * j[u][e];
            }
            kk[r][u] = params.scalar * acc;
        }
        kk[r][r] = kk[r][r] + floor_sq[r];
    }
    // Cholesky (regularize::cholesky_or_diagonal)
    var l: array<f32, 225>;
    var ok = true;
    for (var jj = 0u; jj < n_err; jj++) {
        var d = kk[jj][jj];
        for (var p = 0u; p < jj; p++) {
            d = d - l[jj * 15u + p] * l[jj * 15u + p];
        }
        if !(d > 0.0) {
            ok = false;
            break;
        }
        let ljj = sqrt(d);
        l[jj * 15u + jj] = ljj;
        for (var i = jj + 1u; i < n_err; i++) {
            var v = kk[i][jj];
            for (var p = 0u; p < jj; p++) {
                v = v - l[i * 15u + p] * l[jj * 15u + p];
            }
            l[i * 15u + jj] = v / ljj;
        }
    }
    if !ok {
        for (var i = 0u; i < 225u; i++) {
            l[i] = 0.0;
        }
        for (var r = 0u; r < n_err; r++) {
            let d = kk[r][r];
            l[r * 15u + r] = select(0.0, sqrt(d), d > 0.0);
        }
    }
    var out: MoveKernel;
    if params.n_iter == 1u {
        let tp = pins[b];
        out.pin = tp.pin;
        out.pin_a = tp.pin_a;
        out.pin_b = tp.pin_b;
        out.pin_c = tp.pin_c;
        out.pin_d = tp.pin_d;
        out.beta = tp.beta;
    }
    out.n_err = n_err;
    out.shrink = params.ess_frac;
    for (var k = 0u; k < 16u; k++) {
        out.mean[k / 4u][k % 4u] = mean[k];
    }
    for (var i = 0u; i < 225u; i++) {
        out.l[i / 4u][i % 4u] = l[i];
    }
    kernels[b] = out;
}

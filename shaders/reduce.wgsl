// Segmented max and sum reductions, the shifted weights and their summary
// (N_eff, eq. (70)), and the weighted mean and covariance of the state.
// Twin: src/backend/cpu/reduce.rs (same blocks, same tree, same operations).
//
// One workgroup reduces one block of WG elements of one segment with the tree
// `for s in 128, 64, .., 1 { t[l] = op(t[l], t[l + s]) for l < s }`; missing
// elements are the identity (LOWEST for max, 0 for sum). A pass writes one
// partial per block at index seg * blocks + blk, itself a segmented array of
// `blocks` elements per segment, and the host repeats the pass until one
// value per segment remains.
//
// Infinities: WGSL lets an implementation assume there are none, so log-
// weights are classified on their bits: NaN and -inf mean weight zero and
// become LOWEST, +inf becomes HIGHEST. A segment maximum of LOWEST (no weight
// at all) or HIGHEST (an infinite weight) is degenerate: its weights are set
// to 1 (uniform), as resampling::normalize_log_weights does with 1/N.
//
// Bindings: each entry point uses a subset, named in its comment.
//#import layout
//#import expfix

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> in_a: array<f32>;
@group(0) @binding(2) var<storage, read> in_b: array<f32>;
@group(0) @binding(3) var<storage, read> in_c: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

var<workgroup> tree: array<f32, WG>;
// Channels reduced together by the moment kernels.
const GROUP: u32 = 8u;
var<workgroup> group_tree: array<array<f32, GROUP>, WG>;

// Max tree over tree[0..WG] (reduce::tree_max); the result in tree[0].
fn tree_max(lid: u32) {
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        workgroupBarrier();
        if lid < s {
            tree[lid] = max(tree[lid], tree[lid + s]);
        }
    }
    workgroupBarrier();
}

// Sum tree over tree[0..WG] (reduce::tree_sum); the result in tree[0].
fn tree_sum(lid: u32) {
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        workgroupBarrier();
        if lid < s {
            tree[lid] = tree[lid] + tree[lid + s];
        }
    }
    workgroupBarrier();
}

// GROUP sum trees side by side over group_tree (each the tree of tree_sum).
fn tree_sum_group(lid: u32) {
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        workgroupBarrier();
        if lid < s {
            for (var j = 0u; j < GROUP; j++) {
                group_tree[lid][j] = group_tree[lid][j] + group_tree[lid + s][j];
            }
        }
    }
    workgroupBarrier();
}

// Block maximum of sanitised values (reduce::reduce_max). in_a -> out.
@compute @workgroup_size(WG)
fn reduce_max(@builtin(workgroup_id) wid: vec3<u32>,
              @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg);
    if g >= params.dims.groups {
        return;
    }
    let seg = g / params.dims.blocks;
    let i = (g % params.dims.blocks) * WG + lid;
    var v = LOWEST;
    if i < params.dims.seg_len {
        v = sanitize(in_a[seg * params.dims.seg_len + i]);
    }
    tree[lid] = v;
    tree_max(lid);
    if lid == 0u {
        out[g] = tree[0];
    }
}

// Block sum (reduce::reduce_sum). in_a -> out.
@compute @workgroup_size(WG)
fn reduce_sum(@builtin(workgroup_id) wid: vec3<u32>,
              @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg);
    if g >= params.dims.groups {
        return;
    }
    let seg = g / params.dims.blocks;
    let i = (g % params.dims.blocks) * WG + lid;
    var v = 0.0;
    if i < params.dims.seg_len {
        v = in_a[seg * params.dims.seg_len + i];
    }
    tree[lid] = v;
    tree_sum(lid);
    if lid == 0u {
        out[g] = tree[0];
    }
}

// Block sum of squares (reduce::reduce_sum_sq). in_a -> out.
@compute @workgroup_size(WG)
fn reduce_sum_sq(@builtin(workgroup_id) wid: vec3<u32>,
                 @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg);
    if g >= params.dims.groups {
        return;
    }
    let seg = g / params.dims.blocks;
    let i = (g % params.dims.blocks) * WG + lid;
    var v = 0.0;
    if i < params.dims.seg_len {
        let x = in_a[seg * params.dims.seg_len + i];
        v = x * x;
    }
    tree[lid] = v;
    tree_sum(lid);
    if lid == 0u {
        out[g] = tree[0];
    }
}

// Shifted weights w = exp(logw - max) of each segment (the integer exp of
// shared/expfix.wgsl, bit-identical to the CPU twin), 0 for a zero weight,
// 1 everywhere in a degenerate segment (reduce::exp_weights).
// in_a = log-weights, in_b = per-segment maxima -> out = weights.
@compute @workgroup_size(WG)
fn exp_weights(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let g = group_index(wid, nwg) * WG + lid;
    if g >= params.dims.seg_len * params.dims.segments {
        return;
    }
    let m = in_b[g / params.dims.seg_len];
    let l = sanitize(in_a[g]);
    var w = 1.0;
    if m > LOWEST && m < HIGHEST {
        w = 0.0;
        if l > LOWEST {
            w = exp_nonpositive(l - m);
        }
    }
    out[g] = w;
}

// Weight summary of each segment, four floats [max, sum, sum_sq, n_eff]
// (layout::WeightStats; reduce::weight_stats).
// in_a = maxima, in_b = sums, in_c = sums of squares -> out.
@compute @workgroup_size(WG)
fn weight_stats(@builtin(workgroup_id) wid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let b = group_index(wid, nwg) * WG + lid;
    if b >= params.dims.segments {
        return;
    }
    let s = in_b[b];
    let q = in_c[b];
    var n_eff = 0.0;
    if q > 0.0 {
        n_eff = (s * s) / q;
    }
    out[4u * b] = in_a[b];
    out[4u * b + 1u] = s;
    out[4u * b + 2u] = q;
    out[4u * b + 3u] = n_eff;
}

// First pass of the weighted mean: for each component c, block sums of
// w * x_c, written at ((c * segments + seg) * blocks + blk)
// (reduce::moments_mean). in_a = weights, in_b = state (component c of
// particle i of segment seg at c * stride + seg * seg_len + i) -> out.
// A block is MOMENT_BLOCK particles: thread l first sums particles
// blk * MOMENT_BLOCK + r * WG + l, r = 0..MOMENT_PER_THREAD, in order, then
// the threads' sums go through the tree, GROUP channels at a time (one
// barrier per level for all of them; each channel's tree is tree_sum's).
@compute @workgroup_size(WG)
fn moments_mean(@builtin(workgroup_id) wid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    // workgroup gc: block g of the dispatch's blocks x segments, channel
    // group gc / (blocks x segments) (one tree per workgroup: a barrier in
    // a loop of data-dependent length leaks memory on llvmpipe)
    let gc = group_index(wid, nwg);
    if gc >= params.dims.groups {
        return;
    }
    let base = params.dims.segments * params.dims.blocks;
    let g = gc % base;
    let c0 = (gc / base) * GROUP;
    let n = params.dims.seg_len;
    let seg = g / params.dims.blocks;
    let blk = g % params.dims.blocks;
    let first = blk * MOMENT_BLOCK + lid;
    let d = params.components;
    for (var j = 0u; j < GROUP; j++) {
        var acc = 0.0;
        if c0 + j < d {
            for (var r = 0u; r < MOMENT_PER_THREAD; r++) {
                let i = first + r * WG;
                if i < n {
                    let p = seg * n + i;
                    let v = in_a[p] * in_b[(c0 + j) * params.stride + p];
                    if r == 0u {
                        acc = v;
                    } else {
                        acc = acc + v;
                    }
                }
            }
        }
        group_tree[lid][j] = acc;
    }
    tree_sum_group(lid);
    if lid == 0u {
        for (var j = 0u; j < GROUP && c0 + j < d; j++) {
            out[((c0 + j) * params.dims.segments + seg) * params.dims.blocks + blk] = group_tree[0][j];
        }
    }
}

// Ratio of channel sums to the weight sum of their segment: out[k] =
// in_a[k] / in_b[k % segments] for k in 0..channels * segments, channels =
// components (reduce::moments_finalize). in_a = channel sums, in_b = weight
// sums -> out (means, or covariances).
@compute @workgroup_size(WG)
fn moments_finalize(@builtin(workgroup_id) wid: vec3<u32>,
                    @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) lid: u32) {
    let k = group_index(wid, nwg) * WG + lid;
    if k >= params.components * params.dims.segments {
        return;
    }
    out[k] = in_a[k] / in_b[k % params.dims.segments];
}

// First pass of the weighted covariance about the mean: for each pair
// c <= e (row-major upper triangle, pair index q), block sums of
// (w * (x_c - m_c)) * (x_e - m_e) at ((q * segments + seg) * blocks + blk)
// (reduce::moments_cov), blocks and threads as in moments_mean, GROUP
// pairs per tree. in_a = weights, in_b =
// state, in_c = means (c * segments + seg) -> out.
@compute @workgroup_size(WG)
fn moments_cov(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    // workgroups as in moments_mean, one group of GROUP pairs each
    let gc = group_index(wid, nwg);
    if gc >= params.dims.groups {
        return;
    }
    let base = params.dims.segments * params.dims.blocks;
    let g = gc % base;
    let q0 = (gc / base) * GROUP;
    let n = params.dims.seg_len;
    let seg = g / params.dims.blocks;
    let blk = g % params.dims.blocks;
    let first = blk * MOMENT_BLOCK + lid;
    let d = params.components;
    let pairs = d * (d + 1u) / 2u;
    // (c, e) of pair q0: row c holds the pairs (c, c .. d - 1)
    var c = 0u;
    var rest = q0;
    while c < d && rest >= d - c {
        rest -= d - c;
        c++;
    }
    var e = c + rest;
    for (var j = 0u; j < GROUP; j++) {
        var acc = 0.0;
        if q0 + j < pairs {
            let mc = in_c[c * params.dims.segments + seg];
            let me = in_c[e * params.dims.segments + seg];
            for (var r = 0u; r < MOMENT_PER_THREAD; r++) {
                let i = first + r * WG;
                if i < n {
                    let p = seg * n + i;
                    let dc = in_b[c * params.stride + p] - mc;
                    let de = in_b[e * params.stride + p] - me;
                    let v = (in_a[p] * dc) * de;
                    if r == 0u {
                        acc = v;
                    } else {
                        acc = acc + v;
                    }
                }
            }
        }
        group_tree[lid][j] = acc;
        e++;
        if e == d {
            c++;
            e = c;
        }
    }
    tree_sum_group(lid);
    if lid == 0u {
        for (var j = 0u; j < GROUP && q0 + j < pairs; j++) {
            out[((q0 + j) * params.dims.segments + seg) * params.dims.blocks + blk] = group_tree[0][j];
        }
    }
}

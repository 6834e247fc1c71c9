// Stage `mapr`: MAPR's partial resampling on the device (the reconstruction
// of SPEC "MAPR notes"; backend::cpu::mapr and filter::particle::mapr give
// the rule). Twins: replace_fraction / replacement_count
// (replacement_count), nominate (nominate_histogram, nominate_digit,
// nominate_ties, nominate_mark, nominate_compact), replacement_log_weight
// (nominated_exp, replacement_weight) and mapr (mapr_move).
//
// Per filter b the state words mapr_state[MAPR_WORDS b ..] (layout.wgsl)
// carry m, the radix select's key prefix and remaining rank, and the
// replacements' log-weight from kernel to kernel, so nothing comes back to
// the host.
//
// Nomination of the m lowest log-weights, ties by the lower index (the set
// cpu::mapr::nominate marks): the log-weights map to order-preserving u32
// keys (NaN as -inf, then IEEE total order); four radix passes of 8 bits
// (histogram of the digit among the keys that match the prefix so far,
// then one invocation per filter walks the 256 bins) find the key K of
// the m-th lowest and the rank r among the keys equal to K; an inclusive
// scan of the tie flags (scan.wgsl, exact in f32 for counts below 2^24)
// ranks the ties by index, and a second scan of the mask compacts the
// nominated indices in increasing order into `slots`.
//
// Bindings: log_weights (1), weights (2, normalised), mapr_state (3), hist
// (4, 256 per filter), flags (5), flag_scan (6), kept (7), nominated (8),
// slots (9), control (10, normalize.wgsl::decide's), nom_max (11), nom_sum
// (12), ancestors (13), state (14), kernels (15), counts (16, [replaced,
// injected] per filter), copies (17, the ancestors' states, slot j at j
// like the state).
//#import layout
//#import rng
//#import streams
//#import attitude
//#import moves
//#import expfix

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read_write> log_weights: array<f32>;
@group(0) @binding(2) var<storage, read> weights: array<f32>;
@group(0) @binding(3) var<storage, read_write> mapr_state: array<u32>;
@group(0) @binding(4) var<storage, read_write> hist: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> flags: array<f32>;
@group(0) @binding(6) var<storage, read> flag_scan: array<f32>;
@group(0) @binding(7) var<storage, read_write> kept: array<f32>;
@group(0) @binding(8) var<storage, read_write> nominated: array<f32>;
@group(0) @binding(9) var<storage, read_write> slots: array<u32>;
@group(0) @binding(10) var<storage, read> control: array<f32>;
@group(0) @binding(11) var<storage, read> nom_max: array<f32>;
@group(0) @binding(12) var<storage, read> nom_sum: array<f32>;
@group(0) @binding(13) var<storage, read> ancestors: array<u32>;
@group(0) @binding(14) var<storage, read_write> state: array<f32>;
@group(0) @binding(15) var<storage, read> kernels: array<MoveKernel>;
@group(0) @binding(16) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(17) var<storage, read_write> copies: array<f32>;

const BINS: u32 = 256u;

fn word(seg: u32, w: u32) -> u32 {
    return mapr_state[MAPR_WORDS * seg + w];
}

// Order-preserving key of a log-weight (cpu::mapr::nominate's order: NaN
// as -inf, then f32::total_cmp).
fn order_key(x: f32) -> u32 {
    var bits = bitcast<u32>(x);
    if is_nan_bits(x) {
        bits = 0xFF800000u;
    }
    if (bits & 0x80000000u) != 0u {
        return ~bits;
    }
    return bits | 0x80000000u;
}

// Element index over every filter, or past the end.
fn element(wid: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return group_index(wid, nwg) * WG + lid;
}

// replacement_count: per filter, m = round(rho N) from N_eff (N when the
// filter resampled fully). Params: stride = N, inv_m = 1 / N, scalar =
// rho_min, ess_frac = rho_max. Starts the radix select (prefix 0, rank m)
// and counts the replacements.
@compute @workgroup_size(WG)
fn replacement_count(@builtin(workgroup_id) wid: vec3<u32>,
                     @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) lid: u32) {
    let b = element(wid, nwg, lid);
    if b >= params.dims.segments {
        return;
    }
    let n = params.stride;
    var e = control[4u * b];
    if control[4u * b + 3u] == 0.0 {
        e = f32(n);
    }
    let rho = clamp(1.0 - e * params.inv_m, params.scalar, params.ess_frac);
    let x = rho * f32(n);
    let r = floor(x);
    let mf = select(r, r + 1.0, x - r >= 0.5);
    let m = clamp(u32(max(mf, 0.0)), 1u, max(n, 2u) - 1u);
    mapr_state[MAPR_WORDS * b + MAPR_COUNT] = m;
    mapr_state[MAPR_WORDS * b + MAPR_PREFIX] = 0u;
    mapr_state[MAPR_WORDS * b + MAPR_REMAINING] = m;
    atomicAdd(&counts[2u * b], m);
}

// Radix pass params.n_iter (0..3, most significant digit first): count the
// digit of every key that matches the prefix found so far.
@compute @workgroup_size(WG)
fn nominate_histogram(@builtin(workgroup_id) wid: vec3<u32>,
                      @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let seg = g / n;
    let key = order_key(log_weights[g]);
    let shift = 24u - 8u * params.n_iter;
    if params.n_iter > 0u {
        let hi = shift + 8u;
        if (key >> hi) != (word(seg, MAPR_PREFIX) >> hi) {
            return;
        }
    }
    atomicAdd(&hist[BINS * seg + ((key >> shift) & 0xFFu)], 1u);
}

// Radix pass params.n_iter, per filter: the bin holding the remaining
// rank; its digit joins the prefix, the keys below it leave the rank; the
// bins are cleared for the next pass.
@compute @workgroup_size(WG)
fn nominate_digit(@builtin(workgroup_id) wid: vec3<u32>,
                  @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let b = element(wid, nwg, lid);
    if b >= params.dims.segments {
        return;
    }
    let want = word(b, MAPR_REMAINING);
    var cum = 0u;
    var digit = 0u;
    var before = 0u;
    var found = false;
    for (var d = 0u; d < BINS; d++) {
        let h = atomicLoad(&hist[BINS * b + d]);
        if !found && cum + h >= want {
            digit = d;
            before = cum;
            found = true;
        }
        cum += h;
        atomicStore(&hist[BINS * b + d], 0u);
    }
    let shift = 24u - 8u * params.n_iter;
    mapr_state[MAPR_WORDS * b + MAPR_PREFIX] = word(b, MAPR_PREFIX) | (digit << shift);
    mapr_state[MAPR_WORDS * b + MAPR_REMAINING] = want - before;
}

// The keys equal to the m-th lowest K (flags 1, else 0), for the tie scan.
@compute @workgroup_size(WG)
fn nominate_ties(@builtin(workgroup_id) wid: vec3<u32>,
                 @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let key = order_key(log_weights[g]);
    flags[g] = select(0.0, 1.0, key == word(g / n, MAPR_PREFIX));
}

// The mask (flags: 1 nominated), the kept weights (zero where nominated)
// and the nominated log-weights (the lowest f32 elsewhere, for their max).
@compute @workgroup_size(WG)
fn nominate_mark(@builtin(workgroup_id) wid: vec3<u32>,
                 @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let seg = g / n;
    let l = log_weights[g];
    let key = order_key(l);
    let k = word(seg, MAPR_PREFIX);
    let tie_rank = flag_scan[g];
    let chosen = key < k || (key == k && tie_rank <= f32(word(seg, MAPR_REMAINING)));
    flags[g] = select(0.0, 1.0, chosen);
    kept[g] = select(weights[g], 0.0, chosen);
    nominated[g] = select(LOWEST, l, chosen);
}

// slots[seg N + j] = the index of the j-th nominated particle (flag_scan
// now the inclusive scan of the mask).
@compute @workgroup_size(WG)
fn nominate_compact(@builtin(workgroup_id) wid: vec3<u32>,
                    @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    if flags[g] == 1.0 {
        let seg = g / n;
        slots[seg * n + u32(flag_scan[g]) - 1u] = g % n;
    }
}

// exp(logw - max) of the nominated (0 elsewhere), max the reduced
// nominated maximum.
@compute @workgroup_size(WG)
fn nominated_exp(@builtin(workgroup_id) wid: vec3<u32>,
                 @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    var v = 0.0;
    if flags[g] == 1.0 {
        v = exp_nonpositive(sanitize(log_weights[g]) - nom_max[g / n]);
    }
    nominated[g] = v;
}

// Per filter: the replacements' log-weight mx + (ln s - ln m), -inf when
// no nominated log-weight is finite.
@compute @workgroup_size(WG)
fn replacement_weight(@builtin(workgroup_id) wid: vec3<u32>,
                      @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    let b = element(wid, nwg, lid);
    if b >= params.dims.segments {
        return;
    }
    let mx = nom_max[b];
    var lw = bitcast<f32>(0xFF800000u);
    if mx != LOWEST {
        lw = mx + (ln_positive(nom_sum[b]) - ln_positive(f32(word(b, MAPR_COUNT))));
    }
    mapr_state[MAPR_WORDS * b + MAPR_LOG_WEIGHT] = bitcast<u32>(lw);
}

// mapr: slot j < m of filter seg becomes the copy of ancestors[j] (binding
// 17, filled by resample.wgsl::gather before any slot is written, as
// cpu::mapr::mapr gathers first: the scan of the kept weights can give a
// nominated particle, weight zero, a rounding-sized CDF step, so an ancestor
// may itself be a slot), then takes the measurement draw (its split uniform below
// beta and a pinned sub-state) or the kernel draw; its log-weight becomes
// the replacements'.
@compute @workgroup_size(WG)
fn mapr_move(@builtin(workgroup_id) wid: vec3<u32>,
             @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let g = element(wid, nwg, lid);
    let n = params.dims.seg_len;
    if g >= n * params.dims.segments {
        return;
    }
    let seg = g / n;
    let j = g % n;
    if j >= word(seg, MAPR_COUNT) {
        return;
    }
    let slot = slots[seg * n + j];
    var s: array<f32, 16>;
    for (var c = 0u; c < params.components; c++) {
        s[c] = copies[c * params.stride + g];
    }
    let key = segment_key(params, seg);
    let k = kernels[seg];
    let step = params.rng.step;
    let split = u32_to_unit_f32(philox4x32_10(philox_counter(slot, step, STREAM_SPLIT), key).x);
    if k.pin != 0u && split < k.beta {
        inject_particle(&s, slot, step, key, k);
        atomicAdd(&counts[2u * seg + 1u], 1u);
    } else {
        jitter_particle(&s, slot, step, key, k);
    }
    let dst = seg * n + slot;
    for (var c = 0u; c < params.components; c++) {
        state[c * params.stride + dst] = s[c];
    }
    log_weights[dst] = bitcast<f32>(word(seg, MAPR_LOG_WEIGHT));
}

#!/usr/bin/env bash
# The device check: one prepared run on a machine with an NVIDIA GPU (or any
# hardware Vulkan adapter), in under 8 minutes. It
#   1. builds auvnav in release;
#   2. records the adapter (nvidia-smi, the bench's adapter JSON);
#   3. runs the GPU equivalence tests on the hardware adapter (CI=true, so a
#      missing adapter fails instead of skipping): equivalence.log;
#   4. runs `auvnav bench --filter F` for bootstrap, MAPR and RBPF at
#      N = 10^3 .. 10^7 on the GPU (bench_gpu_F.json; the RBPF's records
#      carry its step and SIR step, no device update figure: part of its
#      update runs on the host) and bootstrap at 10^3 .. 10^6 on the CPU
#      for the ratio (bench_cpu.json), each with its figure beside it;
#   5. runs case 1 of the seed study batched (400 runs, N = 1000, bootstrap
#      and MAPR, --backend gpu --batch 400) and times it against SPEC's
#      2-minute target for the whole study (seed-case1/, study_time.txt);
# and writes everything under docs/results/device/<adapter>/ (and copies it
# to $OUT when that is set, as the device machine's runner expects).
# Each step has its own time limit so the script ends inside its budget; a
# step that runs out says so in its log and the study resumes if rerun.
# CI has no GPU: there the script is only checked for syntax (tests/cli.rs).
set -uo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
elapsed() { echo $(( $(date +%s) - start )); }

adapter=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
[ -n "$adapter" ] || adapter=unknown-adapter
slug=$(echo "$adapter" | tr '[:upper:]' '[:lower:]' | tr -cs 'a-z0-9' '-' | sed 's/^-//; s/-$//')
dest="docs/results/device/$slug"
mkdir -p "$dest"
log="$dest/device_check.log"
: > "$log"
say() { echo "[$(elapsed) s] $*" | tee -a "$log"; }

say "adapter: $adapter -> $dest"
{ nvidia-smi 2>&1; vulkaninfo --summary 2>&1; } > "$dest/adapter.txt" || true

say "build"
if ! timeout 240 cargo build --release --locked --bins --tests >> "$log" 2>&1; then
    say "build failed (see $log)"
fi

say "equivalence tests on the hardware adapter"
CI=true timeout 150 cargo test --release --locked \
    --test compare_gpu_cpu --test gpu_equivalence_mission --test gpu_shaders \
    --test gpu_weight --test gpu_stage_debug --test gpu_batch_runs \
    --test gpu_submissions --test gpu_limits --test gpu_context \
    --test gpu_rbpf_kernels --test gpu_error_moments --test gpu_rbpf_mission \
    > "$dest/equivalence.log" 2>&1
say "equivalence tests: exit $? ($(grep -c '^test .* ok$' "$dest/equivalence.log") ok, $(grep -c 'FAILED' "$dest/equivalence.log") FAILED lines)"

bin=target/release/auvnav
for f in bootstrap mapr rbpf; do
    say "bench, GPU, $f, N = 1e3 .. 1e7"
    timeout 50 "$bin" bench --filter "$f" --backend gpu --n 1e3,1e4,1e5,1e6,1e7 \
        --repeats 3 --sample-ms 50 --out "$dest/bench_gpu_$f.json" >> "$log" 2>&1
    say "bench gpu $f: exit $?"
done
say "bench, CPU, bootstrap, N = 1e3 .. 1e6"
timeout 60 "$bin" bench --filter bootstrap --backend cpu --n 1e3,1e4,1e5,1e6 \
    --repeats 3 --sample-ms 100 --out "$dest/bench_cpu.json" >> "$log" 2>&1
say "bench cpu: exit $?"

left=$(( 460 - $(elapsed) ))
[ "$left" -gt 30 ] || left=30
say "seed study, case 1, bootstrap and MAPR, 400 runs, N = 1000, batched (limit ${left} s)"
t0=$(date +%s%N)
timeout "$left" "$bin" montecarlo --scenario seed --cases 1 --filters bootstrap,mapr \
    --runs 400 --particles 1000 --init truth --backend gpu --batch 400 --quiet \
    --out "$dest/seed-case1" >> "$log" 2>&1
rc=$?
t1=$(date +%s%N)
echo "seed study case 1, bootstrap+mapr, 400 runs, N=1000, --batch 400: exit $rc, wall $(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", (b - a) / 1e9 }') s (SPEC: the whole study, both cases, all filters, in 120 s)" \
    | tee "$dest/study_time.txt" | tee -a "$log"
# keep what comes back small: the report and the per-cell aggregates, not every run's series
"$bin" compact --in "$dest/seed-case1" >> "$log" 2>&1 || true
"$bin" report --in "$dest/seed-case1" >> "$log" 2>&1 || true

say "done"
if [ -n "${OUT:-}" ]; then
    mkdir -p "$OUT/device" && cp -r "$dest" "$OUT/device/"
fi

#!/usr/bin/env bash
# The CPU bootstrap step against the numpy + `particles` baseline, measured in
# one run on the same machine: `auvnav bench` at 1 and 2 threads, then
# benches/numpy_bootstrap.py, then the ratio at N = 10^6 (sir_step, the same
# step the numpy script times), then each stage beside numpy's (`--steps 1`,
# `--stages`). Usage: benches/compare_numpy.sh [OUT_DIR] [PYTHON]
set -euo pipefail
out=${1:-docs/results/bench}
py=${2:-python3}
mkdir -p "$out"
cargo build --release --quiet
for t in 1 2; do
  ./target/release/auvnav bench --filter bootstrap --n 1000,10000,100000,1000000 \
    --backend cpu,gpu --threads "$t" --repeats 5 --out "$out/bench-${t}t.json" --quiet || true
done
# the stages of one step at 10^6 (propagate through one IMU step, as the numpy
# step does), set beside numpy's own stages below
for t in 1 2; do
  ./target/release/auvnav bench --filter bootstrap --n 1000000 --backend cpu --steps 1 \
    --threads "$t" --repeats 5 --out "$out/bench-steps1-${t}t.json" --quiet
done
"$py" benches/numpy_bootstrap.py --n 1000,10000,100000,1000000 --reps 10 --stages \
  --json "$out/numpy-bootstrap-1e6.json"
"$py" - "$out" <<'PY'
import json, sys
d = sys.argv[1]
np_ns = [r for r in json.load(open(f"{d}/numpy-bootstrap-1e6.json"))["records"]
         if r["n"] == 1000000][0]["step_ns_per_particle"]
for t in (1, 2):
    rec = [r for r in json.load(open(f"{d}/bench-{t}t.json"))["records"]
           if r["backend"] == "cpu" and r["n"] == 1000000][0]
    print(f"N=1e6, {t} thread(s): auvnav sir_step {rec['sir_step_ns']:.1f} ns, "
          f"numpy {np_ns:.1f} ns per particle-step: {np_ns / rec['sir_step_ns']:.1f}x; "
          f"of the step, the propagation's random draws alone (noise) "
          f"{rec['noise_ns']:.1f} ns; SPEC's 30x would be {np_ns / 30:.1f} ns")
np_st = [r for r in json.load(open(f"{d}/numpy-bootstrap-1e6.json"))["records"]
         if r["n"] == 1000000][0]["stages_ns_per_particle"]
ours = {t: [r for r in json.load(open(f"{d}/bench-steps1-{t}t.json"))["records"]
            if r["backend"] == "cpu"][0] for t in (1, 2)}
print("N=1e6, stage by stage (ns per particle; auvnav bench --steps 1, medians; numpy --stages, medians):")
print(f"{'stage':10} {'numpy':>8} {'1 thread':>9} {'2 threads':>10} {'ratio 2t':>9}")
for st in ("propagate", "weight", "resample", "noise"):
    a, b = ours[1][f"{st}_ns"], ours[2][f"{st}_ns"]
    print(f"{st:10} {np_st[st]:8.1f} {a:9.1f} {b:10.1f} {np_st[st] / b:8.1f}x")
PY

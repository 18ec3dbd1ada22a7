#!/bin/bash
# Thesis, tuned and model-only gains of the two multibody corners on three validation roads
# (250 m of ISO D-E, seeds 4-6, none seen by the tuner), each recorded by `simulate` at its
# default and recovered by `recover` (the nonlinear sampled recovery) with a 0.1 Hz high pass.
# Prints: corner, seed, gains, max and RMS error raw, max and RMS after the high pass (um).
# The tuned gains are `tune --model M --road` on 50 m of ISO C (seed 1), the model's
# `tune --model M --method model`; both are computed here.
# Usage: docs/gains/validate.sh [ROADREC]   (about 5 min on one core)
set -euo pipefail
R=${1:-target/release/roadrec}
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
h_of() { python3 -c "import sys,json; h=json.load(sys.stdin)['h_per_s']; print('%.6e,%.6e' % (h[0], h[1]))"; }
$R road generate --class C --length-m 50 --seed 1 --out "$W/tune.csv" >/dev/null
for c in macpherson double-wishbone; do
  tuned=$($R --json tune --model $c --road "$W/tune.csv" | h_of)
  model=$($R --json tune --model $c --method model | h_of)
  for seed in 4 5 6; do
    $R road generate --class D-E --length-m 250 --seed $seed --out "$W/v.csv" >/dev/null
    $R simulate --model $c --road "$W/v.csv" --out "$W/a.csv" >/dev/null
    for pair in thesis:8.998e6,1.075e6 tuned:$tuned model:$model; do
      $R --json recover --model $c --accel "$W/a.csv" --truth "$W/v.csv" --out "$W/r.csv" \
        --h-per-s "${pair#*:}" --highpass-hz 0.1 | python3 -c "
import sys, json
d = json.load(sys.stdin)
e = [d[k] * 1e6 for k in ('max_error_m', 'rms_error_m', 'max_error_filtered_m', 'rms_error_filtered_m')]
print('$c', $seed, '${pair%%:*}', '${pair#*:}', ' '.join('%.4f' % v for v in e))"
    done
  done
done

#!/usr/bin/env bash
# Runs every fuzz target for MINUTES minutes each (default 1), one after another, with
# AddressSanitizer, at low priority; prints per target: execs/s, coverage (libFuzzer's cov:
# and ft:), corpus size and crashes. Usage: fuzz/run-all.sh MINUTES [TARGET...]
# Needs cargo-fuzz; RUSTC_BOOTSTRAP=1 lets its nightly-only flags run on the stable toolchain.
set -euo pipefail
cd "$(dirname "$0")"
minutes="${1:-1}"
shift || true
export RUSTC_BOOTSTRAP=1
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(cargo fuzz list)
fi
nice -n 15 cargo fuzz build
# Seeds: golden vectors and encoder output, regenerated so they follow the encoders.
seeds_bin="target/x86_64-unknown-linux-gnu/release/seeds"
"$seeds_bin" corpus
mkdir -p logs
printf '%-10s %10s %8s %8s %8s %8s\n' target execs/s cov ft corpus crashes
for t in "${targets[@]}"; do
    [ "$t" = seeds ] && continue
    mkdir -p "corpus/$t" "artifacts/$t"
    log="logs/$t.log"
    # libFuzzer exits non-zero on a crash; keep going to the next target.
    nice -n 15 cargo fuzz run "$t" "corpus/$t" -- \
        -max_total_time=$((minutes * 60)) -print_final_stats=1 -rss_limit_mb=2048 \
        -artifact_prefix="artifacts/$t/" >"$log" 2>&1 || true
    execs=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
    last=$(grep -E '#[0-9]+.*cov:' "$log" | tail -1)
    cov=$(grep -o 'cov: [0-9]*' <<<"$last" | grep -o '[0-9]*' || echo '?')
    ft=$(grep -o 'ft: [0-9]*' <<<"$last" | grep -o '[0-9]*' || echo '?')
    corpus=$(find "corpus/$t" -type f | wc -l)
    crashes=$(find "artifacts/$t" -type f | wc -l)
    printf '%-10s %10s %8s %8s %8s %8s\n' "$t" "$execs" "$cov" "$ft" "$corpus" "$crashes"
done

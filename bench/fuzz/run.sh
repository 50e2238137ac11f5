#!/usr/bin/env bash
# Fuzzes the service's payload path with the real (rig-trained) model and per-door
# state for a stated time (default 600 s): rounds of mutated real operations, each round
# a new seed, through parse → estimate → door-state judgement → store. Any panic (an
# `IngestError::Internal`) fails the round and stops the run; the seed
# printed reproduces it:
#
#   DOORWATCH_FUZZ_SEED=SEED cargo test --release -p doorwatch-server --test service \
#       -- --exact fuzz::mutated_real_operations_never_panic_the_real_model --nocapture
#
# Usage: bench/fuzz/run.sh [SECONDS] [CASES_PER_ROUND]
set -euo pipefail
cd "$(dirname "$0")/../.."
secs=${1:-600}
cases=${2:-500}
cargo test --release -p doorwatch-server --test service --no-run 2>&1 | tail -1
bin=$(cargo test --release -p doorwatch-server --test service --no-run --message-format=json 2>/dev/null \
  | sed -n 's/.*"executable":"\([^"]*service-[^"]*\)".*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "no test binary found" >&2; exit 1; }
end=$(( $(date +%s) + secs ))
seed=1 rounds=0 acc=0 ref=0
while [ "$(date +%s)" -lt "$end" ]; do
  out=$(DOORWATCH_FUZZ_SEED=$seed DOORWATCH_FUZZ_CASES=$cases "$bin" --exact \
        fuzz::mutated_real_operations_never_panic_the_real_model --nocapture 2>&1) || {
    echo "$out" | tail -30; echo "FAILED at seed $seed" >&2; exit 1; }
  line=$(echo "$out" | grep -o 'fuzz seed [0-9]*: [0-9]* accepted, [0-9]* refused')
  a=$(echo "$line" | sed 's/.*: \([0-9]*\) accepted.*/\1/'); r=$(echo "$line" | sed 's/.*, \([0-9]*\) refused/\1/')
  acc=$((acc + a)); ref=$((ref + r)); rounds=$((rounds + 1)); seed=$((seed + 1))
done
echo "fuzzed ${secs} s: $rounds rounds of $cases cases, $((acc + ref)) payloads ($acc accepted, $ref refused), no panic"

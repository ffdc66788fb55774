#!/usr/bin/env bash
# Builds the fuzz targets (fuzz/) and runs each for a bounded time, starting from its committed seeds in
# fuzz/corpus/<target>/. New inputs the fuzzer finds go to a scratch folder that is removed afterwards,
# so a run never changes the committed corpus. A crash (panic, failed assertion, timeout, out of memory)
# fails the run; libFuzzer saves the input under fuzz/artifacts/<target>/ and it is printed in hex.
#
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]     SECONDS per target (default 10), targets default all
#
# Needs scripts/setup-fuzz.sh. See docs/fuzzing.md.
set -euo pipefail
cd "$(dirname "$0")/.."

SECS=${1:-10}
shift $(( $# > 0 ? 1 : 0 ))
# Release code with debug assertions and overflow checks, no sanitizer: the targets are safe Rust
# parsers, where a panic is the failure to find, and an ASan build would double the build time.
FLAGS=(--release --debug-assertions --sanitizer none)
FUZZ=(cargo +nightly fuzz)

if [ $# -gt 0 ]; then
  TARGETS=("$@")
else
  mapfile -t TARGETS < <("${FUZZ[@]}" list)
fi

start=$(date +%s)
nice -n 10 "${FUZZ[@]}" build "${FLAGS[@]}"
built=$(date +%s)
echo "fuzz: built ${#TARGETS[@]} targets in $((built - start)) s"

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
failed=()
for t in "${TARGETS[@]}"; do
  mkdir -p "$scratch/$t"
  log="$scratch/$t.log"
  # The scratch folder comes first: libFuzzer writes what it finds to the first corpus folder only.
  if nice -n 10 "${FUZZ[@]}" run "${FLAGS[@]}" "$t" "$scratch/$t" "fuzz/corpus/$t" -- \
      -max_total_time="$SECS" -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
    echo "fuzz: $t: ok, ${runs:-?} runs in ${SECS} s (${rate:-?} exec/s, ${cov:-cov: ?})"
  else
    failed+=("$t")
    echo "fuzz: $t: FAILED"
    # The panic message and libFuzzer's verdict; the backtrace and long values cut.
    grep -A 6 'panicked at' "$log" | cut -c 1-400 || true
    grep -E '^(==[0-9]+== ERROR|SUMMARY|MS:|artifact_prefix)' "$log" | cut -c 1-400 || true
    for a in fuzz/artifacts/"$t"/*; do
      [ -f "$a" ] || continue
      echo "fuzz: $t: input $a ($(wc -c <"$a") bytes):"
      od -A d -t x1 "$a" | head -n 40
    done
  fi
done
echo "fuzz: ${#TARGETS[@]} targets, ${#failed[@]} failed, $(( $(date +%s) - start )) s in all"
[ ${#failed[@]} -eq 0 ]

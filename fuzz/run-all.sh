#!/usr/bin/env bash
# Runs every fuzz target from its seed corpus (fuzz/corpus/TARGET, left unchanged; new
# inputs go to a scratch folder), with libFuzzer's limits on time per input and memory.
#   fuzz/run-all.sh RUNS              each target for RUNS executions (CI: 20000)
#   fuzz/run-all.sh --time SECONDS    each target for SECONDS of wall time
# FUZZ_TARGETS="a b" runs only those; FUZZ_SCRATCH=DIR keeps the new inputs and logs.
# Prints one line per target: executions, seconds, corpus size, and whether it failed.
# Exits non-zero when a target finds a crash, a timeout or a memory blow-up; the input
# is left in fuzz/artifacts/TARGET/.
set -euo pipefail
cd "$(dirname "$0")"
if [ "${1:-}" = "--time" ]; then
  limit=(-max_total_time="${2:?seconds}")
else
  limit=(-runs="${1:-20000}")
fi
scratch="${FUZZ_SCRATCH:-$(mktemp -d)}"
targets="${FUZZ_TARGETS:-$(cargo +nightly fuzz list)}"
cargo +nightly fuzz build -s none
status=0
for t in $targets; do
  mkdir -p "$scratch/$t"
  log="$scratch/$t.log"
  start=$(date +%s)
  if cargo +nightly fuzz run -s none "$t" "$scratch/$t" "corpus/$t" -- \
      "${limit[@]}" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 \
      -print_final_stats=1 >"$log" 2>&1; then
    result=ok
  else
    result=FAILED
    status=1
  fi
  secs=$(( $(date +%s) - start ))
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  units=$(ls "$scratch/$t" | wc -l)
  printf '%-16s %10s execs %6s s  %5s new inputs  %s\n' "$t" "$execs" "$secs" "$units" "$result"
  if [ "$result" = FAILED ]; then
    tail -40 "$log"
  fi
done
exit $status

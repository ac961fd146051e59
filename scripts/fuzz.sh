#!/usr/bin/env bash
# Fuzzing (docs/fuzzing.md): builds the libFuzzer targets of tests/fuzz (clang, ASan + UBSan) in
# build/fuzz and runs each for SECONDS, then the atheris harness of the Python layer, one run per
# target, for SECONDS each. Prints per target the runs done and the crashes found; exits non-zero
# when any target crashed, leaked, ran out of memory or timed out (its reproducer is in
# build/fuzz/artifacts/<target>/, the fuzzer's output in build/fuzz/logs/<target>.log).
#
#   bash scripts/fuzz.sh            # 20 s per target
#   bash scripts/fuzz.sh 10         # what CI runs (scripts/quickstart.sh test)
#   bash scripts/fuzz.sh 300        # a longer run
#   FUZZ_FORK=1 bash scripts/fuzz.sh 300   # keep going after a crash (libFuzzer -fork=1
#                                          # -ignore_crashes=1) and count every crash
#
# Needs clang with libFuzzer (Debian 12: apt-get install clang) and atheris in .venv
# (.venv/bin/pip install atheris); PYTHON overrides the interpreter (default .venv/bin/python),
# which must have safereflex installed. The inputs the fuzzers add go to build/fuzz/corpus/;
# the seeds in tests/fuzz/corpus/ and the repository's robot data are only read.
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

seconds="${1:-20}"
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "usage: bash scripts/fuzz.sh [SECONDS per target, default 20]" >&2
  exit 2
fi
python="${PYTHON:-.venv/bin/python}"
build=build/fuzz

if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: clang++ not found; on Debian 12: apt-get install -y clang (libFuzzer comes with libclang-rt-14-dev)" >&2
  exit 2
fi
if ! "$python" -c 'import atheris, safereflex' 2>/dev/null; then
  echo "fuzz.sh: $python cannot import atheris and safereflex; install them (.venv/bin/pip install atheris)" >&2
  exit 2
fi

echo "==> building the fuzz targets ($build)"
generator=()
[ -f "$build/CMakeCache.txt" ] || ! command -v ninja >/dev/null || generator=(-G Ninja)
cmake -S tests/fuzz -B "$build" "${generator[@]}" -DCMAKE_CXX_COMPILER=clang++ >/dev/null || exit 1
nice cmake --build "$build" -j2 || exit 1

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
export LSAN_OPTIONS="suppressions=$PWD/tests/fuzz/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
mode=()
[ "${FUZZ_FORK:-0}" = 1 ] && mode=(-fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1)

failed=0
summary=()

# run NAME MAX_LEN COMMAND... -- SEED_DIR...: one fuzzer run, its figures into summary
run() {
  local name="$1" max_len="$2"
  shift 2
  local cmd=()
  while [ "$1" != "--" ]; do cmd+=("$1"); shift; done
  shift
  local work="$build/corpus/$name" art="$build/artifacts/$name" log="$build/logs/$name.log"
  mkdir -p "$work" "$build/logs"
  rm -rf "$art" && mkdir -p "$art"
  echo "==> $name: ${seconds} s"
  nice "${cmd[@]}" "${mode[@]}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len="$max_len" \
    -print_final_stats=1 -artifact_prefix="$art/" "$work" "$@" >"$log" 2>&1
  local rc=$?
  local runs
  runs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  [ -n "$runs" ] || runs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  local crashes
  crashes=$(find "$art" -type f | wc -l)
  grep -E '^#[0-9]+.*DONE|^#[0-9]+:' "$log" | tail -1
  local line
  line=$(printf '%-18s %10s runs  %3d crashes' "$name" "${runs:-?}" "$crashes")
  if [ "$rc" -ne 0 ] || [ "$crashes" -ne 0 ]; then
    failed=1
    line="$line  FAILED (exit $rc): see $log and $art/"
    grep -E 'INVARIANT|UNEXPECTED|ERROR: |runtime error|SUMMARY' "$log" | sort | uniq -c | head -5
  fi
  echo "$line"
  summary+=("$line")
}

robots=(tests/data/robots python/safereflex/data/models)
run fuzz_urdf 16384 "$build/fuzz_urdf" -- tests/fuzz/corpus/fuzz_urdf "${robots[@]}"
run fuzz_drive_file 8192 "$build/fuzz_drive_file" -- tests/fuzz/corpus/fuzz_drive_file "${robots[@]}"
run fuzz_rigid_tick 4096 "$build/fuzz_rigid_tick" -- tests/fuzz/corpus/fuzz_rigid_tick
run fuzz_elastic_tick 4096 "$build/fuzz_elastic_tick" -- tests/fuzz/corpus/fuzz_elastic_tick

harness=tests/fuzz/atheris_bindings.py
run atheris_urdf 16384 "$python" "$harness" --target urdf -- tests/fuzz/corpus/fuzz_urdf "${robots[@]}"
run atheris_config 8192 "$python" "$harness" --target config -- tests/fuzz/corpus/atheris_config examples/configs
run atheris_rigid 4096 "$python" "$harness" --target rigid --
run atheris_elastic 4096 "$python" "$harness" --target elastic --

echo
echo "==> fuzzing summary (${seconds} s per target)"
printf '%s\n' "${summary[@]}"
exit "$failed"

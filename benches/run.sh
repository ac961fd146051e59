#!/usr/bin/env bash
# Build and run every C++ benchmark of issue 6, from a clone (after scripts/quickstart.sh has set
# up the machine: Debian's libbenchmark-dev, liborocos-kdl-dev, cmake and ninja in .venv):
#
#   bash benches/run.sh
#
# Pinocchio comes from the PyPI wheel `pin` (.venv/bin/pip install pin): when its cmeel.prefix is
# found under .venv the build uses it (SAFEREFLEX_BENCH_PINOCCHIO=ON), else the Pinocchio rows are
# left out. Settings by environment variable:
#   BUILD=build/bench   build directory           PINOCCHIO=auto|ON|OFF
#   CPU=1               core to pin the runs to (taskset; empty: no pinning)
#   REPS=5              Google Benchmark repetitions (the tables show their median)
#   MIN_TIME=0.2        seconds per repetition (Google Benchmark 1.7.1 takes a plain number)
#   TICKS=1000000       ticks per latency scenario    JOBS=2  build jobs
# Results: $BUILD/results/{dynamics.json (Google Benchmark), dynamics_summary.json (the ratio
# tables), dynamics.txt, tick.json, tick.txt, python.json, python.txt (benches/bench_python.py)}.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
BUILD="${BUILD:-build/bench}"
PINOCCHIO="${PINOCCHIO:-auto}"
CPU="${CPU-1}"
REPS="${REPS:-5}"
MIN_TIME="${MIN_TIME:-0.2}"
TICKS="${TICKS:-1000000}"
JOBS="${JOBS:-2}"
export PATH="$root/.venv/bin:$PATH"

if [ "$PINOCCHIO" = auto ]; then
  if compgen -G "$root/.venv/lib/python3*/site-packages/cmeel.prefix/lib/cmake/pinocchio" >/dev/null; then
    PINOCCHIO=ON
  else
    PINOCCHIO=OFF
    echo "run.sh: no Pinocchio wheel under .venv (.venv/bin/pip install pin): benchmarking without it" >&2
  fi
fi
mkdir -p "$BUILD"
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSAFEREFLEX_BUILD_BENCHES=ON \
  -DSAFEREFLEX_BENCH_PINOCCHIO="$PINOCCHIO" >"$BUILD/configure.log" 2>&1 ||
  { cat "$BUILD/configure.log" >&2; exit 1; }
cmake --build "$BUILD" --parallel "$JOBS"

pin=()
if [ -n "$CPU" ] && command -v taskset >/dev/null && [ "$(nproc)" -gt "$CPU" ]; then pin=(taskset -c "$CPU"); fi
results="$BUILD/results"
mkdir -p "$results"
{
  echo "# $(date -u +%FT%TZ) $(uname -srm); $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | xargs)"
  echo "# run: ${pin[*]:-unpinned}, load average $(cut -d' ' -f1-3 /proc/loadavg)"
} | tee "$results/machine.txt"
"${pin[@]}" "$BUILD/benches/safereflex_bench_dynamics" --benchmark_repetitions="$REPS" \
  --benchmark_min_time="$MIN_TIME" --benchmark_display_aggregates_only=true \
  --benchmark_out="$results/dynamics.json" --benchmark_out_format=json \
  --summary_json="$results/dynamics_summary.json" | tee "$results/dynamics.txt"
"${pin[@]}" "$BUILD/benches/safereflex_bench_tick" --ticks="$TICKS" --json="$results/tick.json" | tee "$results/tick.txt"
# the Python side (binding overhead, batch residual against NumPy + Pinocchio), when the package is installed
if "$root/.venv/bin/python" -c "import safereflex" 2>/dev/null; then
  core=()
  [ -n "$CPU" ] && core=(--core "$CPU")
  "$root/.venv/bin/python" benches/bench_python.py "${core[@]}" --json "$results/python.json" | tee "$results/python.txt"
else
  echo "run.sh: safereflex is not installed in .venv (bash scripts/quickstart.sh test): no Python benchmark" >&2
fi
echo "run.sh: results in $results"

#!/usr/bin/env bash
# The README's quick start: sets everything up on a Debian 12 machine (as root) and runs a job.
#
#   bash scripts/quickstart.sh main   # the main job: the paper's experiments on the built-in arm -> results/reproduce
#   bash scripts/quickstart.sh test   # every test: C++ (ctest, also under ASan + UBSan; threads under TSan),
#                                     # the 10^7-tick soak, the installed-package consumer and the embedding
#                                     # example, Python (pytest), the fuzz targets (10 s each)
#
# Set-up, each step skipped when already done: Debian packages (apt), a virtual environment in
# .venv, the C++ build in build/cpp, and the Python package (pip install . into .venv, with an
# incremental CMake build in build/py).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
job="${1:-}"
case "$job" in main | test) ;; *) echo "usage: bash scripts/quickstart.sh main|test" >&2; exit 2 ;; esac

step() { printf '\n==> %s\n' "$*"; }

APT_PACKAGES=(g++ clang libeigen3-dev liborocos-kdl-dev liburdfdom-dev libtomlplusplus-dev libassimp-dev libgtest-dev libbenchmark-dev)

install_debian_packages() {
  local missing=()
  command -v python3 >/dev/null || missing+=(python3)
  for p in "${APT_PACKAGES[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if command -v python3 >/dev/null; then
    python3 -c 'import venv, ensurepip' 2>/dev/null || missing+=(python3-venv)
    [ -f "$(python3 -c 'import sysconfig; print(sysconfig.get_paths()["include"])')/Python.h" ] || missing+=(python3-dev)
  else
    missing+=(python3-venv python3-dev)
  fi
  if [ "${#missing[@]}" -gt 0 ]; then
    step "installing Debian packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  fi
}

setup_venv() {
  if [ ! -x .venv/bin/python ]; then
    step "creating the virtual environment .venv"
    python3 -m venv .venv
  fi
  local want=("scikit-build-core>=0.8" "pybind11>=2.10" "numpy>=1.21" "tomli-w>=1.0" "scipy>=1.7" "cmake>=3.18" ninja "matplotlib>=3.5")
  [ "$job" = test ] && want+=("pytest>=7" "pin>=2.7" "mujoco>=3.14" "rosbags>=0.11" "pybind11-stubgen==3.0.0" "atheris>=3.0" "pytest-xdist>=3.0")
  step "Python packages: ${want[*]}"
  .venv/bin/python -m pip install -q --disable-pip-version-check "${want[@]}"
  step "building and installing safereflex into .venv"
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-build-isolation --no-deps .
}

run_tests() {
  local prefix="$PWD/build/install"
  step "C++ library and tests (build/cpp)"
  cmake -S . -B build/cpp -G Ninja -DSAFEREFLEX_BUILD_TESTS=ON -DCMAKE_INSTALL_PREFIX="$prefix" >/dev/null
  cmake --build build/cpp
  ctest --test-dir build/cpp --output-on-failure
  step "the soak: 10^7 ticks of noisy free motion in closed loop (tests/cpp/soak.cpp)"
  build/cpp/tests/cpp/safereflex_soak 10000000
  # The sanitizer builds use clang (a second compiler over the same code; it compiles the
  # Eigen-heavy tests at -O1 about four times faster than g++ -O2 -g).
  step "C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer (build/asan, clang)"
  CC=clang CXX=clang++ cmake -S . -B build/asan -G Ninja -DSAFEREFLEX_BUILD_TESTS=ON -DSAFEREFLEX_SANITIZE=address,undefined \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
  cmake --build build/asan
  # The longest tests (the eleven of 595 of the 1074 CPU-s under ASan, 30 to 157 s each, and the
  # elastic closed loops of GUIDED and declared contacts) run in full in
  # build/cpp above; under the sanitizers their code runs in the shorter tests of the same suites
  # (the plants, both pipelines and the simulation each keep tests of their own here).
  local asan_long=(ElasticPlant.EnergyIsConservedAtFourthOrder ElasticPlant.ApproachesTheRigidLimitAsKGrows
    Simulation.HumanArmIsPushedAwayAndAScriptedPushMovesTheReactingArm Simulation.FreeMotionAlongTheBalloonPathRaisesNoAlarm
    Simulation.BalloonInTheWayIsDetectedAndTauKIsJTransposeF Simulation.SameConfigGivesABitwiseIdenticalTrace
    ElasticPipeline.StrategyTwoDoesNotPullBackStrategyOneDoes ElasticPipeline.NoAllocationOver10kTicksThroughTheReaction
    ElasticPipeline.StrategyZeroNeverRequestsTheBrake RigidPipeline.ReactsAlongFigureOneAndResumesOnlyOnRequest
    ElasticControl.Lwr3SettlesAtThetaFinWithTheTorqueHeldOverAThirdOfAMillisecond
    Guidance.ElasticPushIsGuidedReleasedAndTheTaskResumes Guidance.ElasticPushPastTheCollisionLevelBecomesAReflex
    DeclaredContact.ElasticDeclaredPressKeepsTheTaskGoing)
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --test-dir build/asan -j"$(nproc)" --output-on-failure \
    -E "^($(IFS='|'; echo "${asan_long[*]}"))\$"
  step "the threading test under ThreadSanitizer (build/tsan, clang)"
  CC=clang CXX=clang++ cmake -S . -B build/tsan -G Ninja -DSAFEREFLEX_BUILD_TESTS=ON -DSAFEREFLEX_SANITIZE=thread \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
  cmake --build build/tsan --target safereflex_thread_tests
  TSAN_OPTIONS=halt_on_error=1 build/tsan/tests/cpp/safereflex_thread_tests
  step "installing the C++ package into $prefix and building a consumer against it"
  cmake --install build/cpp >/dev/null
  cmake -S tests/packaging/consumer -B build/consumer -G Ninja -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
  cmake --build build/consumer
  build/consumer/consumer "$prefix/share/safereflex/models"
  step "examples/embed_in_controller.cpp against the install tree: the pipeline against the simulator in real time"
  cmake -S examples -B build/embed -G Ninja -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
  cmake --build build/embed
  # Exit 3 is a machine that did not keep the period (a shared CI runner is not real-time): the
  # pipeline faulted on the gap as it must. Any other non-zero exit fails the run.
  rc=0
  build/embed/embed_in_controller "$prefix/share/safereflex/models" 3 1000 1.0 || rc=$?
  [ "$rc" -eq 0 ] || [ "$rc" -eq 3 ] || { echo "embed_in_controller failed (exit $rc)" >&2; exit "$rc"; }
  step "Python tests"
  .venv/bin/python -m pytest -q -n "$(nproc)" tests/python   # pytest-xdist: one worker per core
  step "fuzzing: every libFuzzer and atheris target for 10 s (scripts/fuzz.sh; seeds in tests/fuzz/corpus)"
  bash scripts/fuzz.sh 10
}

install_debian_packages
setup_venv
export PATH="$PWD/.venv/bin:$PATH"
if [ "$job" = main ]; then
  step "main job: the paper's experiments on the built-in DLR-III-like arm"
  safereflex reproduce --out results/reproduce
else
  run_tests
fi

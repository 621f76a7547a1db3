#!/bin/bash
# .ci/arm64_stage.sh -- CI stage (issue 20), called from .ci/run:
# the whole suite on the Raspberry Pi stand-in (Debian 12 arm64 under qemu-user,
# cortex-a72 = the Pi 4's CPU, PyPI's aarch64 wheels), see /work/shared/arm64/README.md.
#
#   bash .ci/arm64_stage.sh
#
# Stages (each one's wall time is printed, and a table of them at the end):
#   stand-in   build the root, or reuse it when it is complete and has the apt packages
#              asked for (the root lives outside the clone: $ARM64_ROOT)
#   copy-in    copy this clone to /src/dynalab-ci inside (no .git, venvs, caches)
#   install    pip install '.[test,fast]' into the root's venv (/opt/venv, PyPI wheels; fast:
#              numba, so the compiled loop's tests run here too, DYNALAB_REQUIRE_NUMBA=1)
#   suite      python -m pytest -q -n auto over the whole suite inside (one xdist worker
#              per core, ARM64_TEST_WORKERS to choose), summary line printed
#   suite-debian  (ARM64_WITH_DEBIAN_PY=1) the apt-only set-up: Debian's python3-numpy,
#              -scipy, -matplotlib, -sympy, -pytest(-xdist), a --system-site-packages venv made
#              by `sh dl test` (the README's way on Raspberry Pi OS)
#
# Knobs: ARM64_SETUP (the set-up script; default /work/shared/arm64/setup_arm64.sh),
#   ARM64_ROOT (default $HOME/.cache/arm64root), ARM64_WITH_OCTAVE=1 (GNU Octave inside:
#   the parity tests run, DYNALAB_REQUIRE_OCTAVE=1), ARM64_WITH_DEBIAN_PY=1 (above),
#   ARM64_PYTEST_ARGS (extra pytest arguments, e.g. "-x" or a test file).
#
# Measured 2026-12-16 on the shared 2-core machine (load 2-6, so upper bounds; issue 20):
#   stand-in from scratch, PyPI venv only ............ 815 s (pip 218, apt 251, debootstrap 144)
#   stand-in from scratch, + octave and Debian's python3-* (ARM64_WITH_OCTAVE=1
#     ARM64_WITH_DEBIAN_PY=1) ......................... 2186 s (apt-get install alone 1164 s)
#   stand-in reused ................................... 0 s (a dpkg -s check when apt packages are asked for)
#   copy-in 0 s; install 34-43 s (+27 s for numba, `fast`)
#   the compiled loop's tests alone (66, PyPI's numba 0.68.1 under emulation): 640 s
#     with the machine loaded by other work, 2026-12-16 (a compile takes 10-60 s here)
#   suite, PyPI wheels, no Octave: 748 passed, 172 skipped, 733 s wall
#   suite, Debian's python3-* (numpy 1.24.2) + Octave 7.3, all 923 tests: 984 s wall
#     (1 failure, not the sweep's: test_export_m.py::...[vanderpol], Octave vs dynalab
#     3.2e-12 > its bound 1e-12 on aarch64; open, see the report of issue 20)
#   suite-debian venv creation + install through `sh dl`: ~100 s
# Keep the root between CI runs (cache $ARM64_ROOT): a cold build with Octave takes ~40 % of
# a 90-minute budget by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
clone=$PWD
SETUP=${ARM64_SETUP:-$clone/../shared/arm64/setup_arm64.sh}
export ARM64_ROOT=${ARM64_ROOT:-$HOME/.cache/arm64root}
with_octave=${ARM64_WITH_OCTAVE:-0}
with_debian=${ARM64_WITH_DEBIAN_PY:-0}
read -r -a pytest_args <<<"${ARM64_PYTEST_ARGS:-}"
logs=$(mktemp -d)

apt=()
[ "$with_octave" = 1 ] && apt+=(octave octave-control)
[ "$with_debian" = 1 ] && apt+=(python3-numpy python3-scipy python3-matplotlib python3-sympy python3-pytest
                                python3-pytest-xdist python3-dask python3-distributed python3-tqdm
                                python3-numba)

times=()
failed=()
report() {
    echo "== arm64 stage times (wall) =="
    local line
    for line in "${times[@]}"; do echo "  $line"; done
    [ ${#failed[@]} -eq 0 ] || echo "  FAILED: ${failed[*]}"
}
trap report EXIT

# stage NAME CMD...: run CMD, print and keep its wall time; a failing stage is recorded
# and the next stages still run (the exit code at the end says whether any failed).
stage() {
    local name=$1 t0=$EPOCHREALTIME rc=0 dt; shift
    echo "== arm64 stage $name =="
    "$@" || rc=$?
    dt=$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN{printf "%.0f", b-a}')
    times+=("$(printf '%-13s %6ss  rc=%s' "$name" "$dt" "$rc")")
    echo "== arm64 stage $name: ${dt}s (rc=$rc) =="
    [ "$rc" -eq 0 ] || failed+=("$name")
    return 0
}

inside() { ARM64_CWD=/src/dynalab-ci bash "$SETUP" run "$@"; }

root_complete() {
    [ -f "$ARM64_ROOT/var/lib/arm64-setup/apt.done" ] && [ -x "$ARM64_ROOT/opt/venv/bin/python" ] \
        && grep -q "SMOKE OK" "$ARM64_ROOT.logs/smoke.log" 2>/dev/null || return 1
    # shellcheck disable=SC2068
    [ ${#apt[@]} -eq 0 ] || bash "$SETUP" run dpkg -s ${apt[@]} >/dev/null 2>&1
}

build_or_reuse() {
    if root_complete; then
        echo "reusing the stand-in at $ARM64_ROOT"
        return 0
    fi
    # The set-up script skips finished steps; with ARM64_APT_PKGS it (re)runs the apt steps.
    ARM64_APT_PKGS="${apt[*]}" bash "$SETUP"
}

copy_in() {
    local p
    p=$(bash "$SETUP" copy-in "$clone" dynalab-ci)
    [ "$p" = /src/dynalab-ci ] || { echo "copy-in went to $p" >&2; return 1; }
}

# run_pytest LOG CMD...: run a pytest command inside, print its summary line; exit code 5
# ("no tests collected") counts as a failure, as in .ci/run.
run_pytest() {
    local log=$1 rc=0; shift
    inside "$@" >"$log" 2>&1 || rc=$?
    tail -n 30 "$log"
    echo "summary: $(grep -E '(passed|failed|error|no tests ran)' "$log" | tail -n 1)"
    [ "$rc" -ne 5 ] || { echo "no tests collected" >&2; return 5; }
    return "$rc"
}

suite() {
    local env=(env MPLBACKEND=Agg DYNALAB_CACHE_DIR=/tmp/dynalab-ci-cache
               DYNALAB_TEST_TIME_FACTOR="${ARM64_TIME_FACTOR:-30}" DYNALAB_REQUIRE_DASK=1
               DYNALAB_REQUIRE_NUMBA=1)
    [ "$with_octave" = 1 ] && env+=(DYNALAB_REQUIRE_OCTAVE=1)
    inside rm -rf /tmp/dynalab-ci-cache
    # one pytest-xdist worker per core, as sh dl test runs them (each emulated apart)
    run_pytest "$logs/suite.log" "${env[@]}" python -m pytest -q -p no:cacheprovider \
        -n "${ARM64_TEST_WORKERS:-auto}" --dist loadfile "${pytest_args[@]}"
}

suite_debian() {
    local env=(env MPLBACKEND=Agg DYNALAB_CACHE_DIR=/tmp/dynalab-ci-cache-deb PYTHON=/usr/bin/python3
               DYNALAB_TEST_TIME_FACTOR="${ARM64_TIME_FACTOR:-30}" DYNALAB_REQUIRE_DASK=1
               DYNALAB_VENV=/opt/dynalab-ci-debvenv DYNALAB_VENV_FLAGS=--system-site-packages
               DYNALAB_REQUIRE_NUMBA=1)
    [ "$with_octave" = 1 ] && env+=(DYNALAB_REQUIRE_OCTAVE=1)
    inside rm -rf /opt/dynalab-ci-debvenv /tmp/dynalab-ci-cache-deb
    run_pytest "$logs/suite-debian.log" "${env[@]}" sh dl test -q -p no:cacheprovider "${pytest_args[@]}"
}

stage stand-in build_or_reuse
if [ ${#failed[@]} -eq 0 ]; then
    stage copy-in copy_in
    stage install inside python -m pip install -q '.[test,fast]'
    stage suite suite
    # The apt-only set-up last, and only while the CI's time allows (ARM64_DEBIAN_BEFORE:
    # a time in epoch seconds; a cold build of the stand-in leaves no room for it).
    if [ "$with_debian" = 1 ]; then
        if [ -n "${ARM64_DEBIAN_BEFORE:-}" ] && [ "$(date +%s)" -ge "$ARM64_DEBIAN_BEFORE" ]; then
            echo "== arm64 stage suite-debian: skipped, not enough CI time left =="
            times+=("suite-debian  skipped (time)")
        else
            stage suite-debian suite_debian
        fi
    fi
fi
[ ${#failed[@]} -eq 0 ]

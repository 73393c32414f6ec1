#!/usr/bin/env bash
# Fuzzes LocalizePair request decoding and validation (tests/localize_service/
# localize_request_fuzzer.cc) with libFuzzer, ASan and UBSan for a bounded time:
#   tools/fuzz-localize.sh [SECONDS]        # default 60; tools/test.sh (CI) runs 30
# Builds a clang configuration of its own in $NOCTUA_FUZZ_BUILD_DIR (default build-fuzz/;
# tools/test.sh points it at its sanitizer build, configured the same way, and sets
# NOCTUA_FUZZ_BUILD_TYPE=Debug, so that nothing is built twice),
# seeds a corpus, runs, and exits non-zero on any crash, sanitizer report, timeout or
# out-of-memory, and when clang++ or libFuzzer is missing (install them with
# tools/install-deps.sh: clang, libclang-rt-14-dev). It never skips.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-60}"
build="${NOCTUA_FUZZ_BUILD_DIR:-$root/build-fuzz}"
jobs="${NOCTUA_JOBS:-$(nproc)}"

fail() { echo "fuzz-localize: FAILED: $*" >&2; exit 1; }

command -v clang++ >/dev/null || fail "clang++ not found (tools/install-deps.sh installs clang)"
probe="$(mktemp -d)"
trap 'rm -rf "$probe"' EXIT
printf 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }\n' \
  >"$probe/probe.cc"
clang++ -fsanitize=fuzzer,address,undefined "$probe/probe.cc" -o "$probe/probe" 2>"$probe/err" ||
  fail "clang++ cannot link libFuzzer (install libclang-rt-14-dev): $(head -c 400 "$probe/err")"

echo "== fuzz-localize: configuring $build (clang, ASan + UBSan + libFuzzer coverage)"
cmake -S "$root" -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE="${NOCTUA_FUZZ_BUILD_TYPE:-RelWithDebInfo}" \
  -DCMAKE_CXX_COMPILER="$(command -v clang++)" \
  -DNOCTUA_FUZZ=ON -DNOCTUA_SANITIZE=ON -DNOCTUA_WITH_TORCH=OFF -DNOCTUA_BUILD_BENCH=OFF \
  >"$probe/cmake.log" 2>&1 || { tail -40 "$probe/cmake.log" >&2; fail "cmake configure"; }
echo "== fuzz-localize: building"
ninja -C "$build" -j "$jobs" localize_request_fuzzer localize_fuzz_seeds >"$probe/ninja.log" 2>&1 ||
  { tail -60 "$probe/ninja.log" >&2; fail "build"; }

corpus="$build/fuzz/corpus"
seeds="$build/fuzz/seeds"
artifacts="$build/fuzz/artifacts"
mkdir -p "$corpus" "$artifacts"
"$build/fuzz/localize_fuzz_seeds" "$seeds"

echo "== fuzz-localize: fuzzing for ${seconds} s"
set +e
ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:allocator_may_return_null=1" \
UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1" \
  "$build/fuzz/localize_request_fuzzer" "$corpus" "$seeds" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=300000 \
    -print_final_stats=1 -artifact_prefix="$artifacts/" >"$probe/fuzz.log" 2>&1
rc=$?
set -e
grep -E '^(#[0-9]+.*(DONE|pulse)|Done [0-9]+ runs|stat::number_of_executed_units|stat::peak_rss_mb)' \
  "$probe/fuzz.log" | tail -5 || true
if [ "$rc" -ne 0 ] || grep -qE 'ERROR: (AddressSanitizer|libFuzzer|LeakSanitizer)|runtime error:' \
  "$probe/fuzz.log"; then
  tail -80 "$probe/fuzz.log" >&2
  fail "libFuzzer exit $rc; crashing inputs in $artifacts"
fi
runs="$(grep -oE 'stat::number_of_executed_units: [0-9]+' "$probe/fuzz.log" | grep -oE '[0-9]+$' || echo 0)"
[ "${runs:-0}" -gt 0 ] || fail "the fuzzer executed no input"
echo "fuzz-localize: ${runs} inputs in ${seconds} s, no crash and no sanitizer report"

#!/usr/bin/env bash
# web-check.sh - the WebAssembly product's checks (issue 15), run after scripts/embed-check.sh
# (which makes the test vectors under target/selftest/ and the host's `mvc`):
#   1. builds mvc-wasm (release, SIMD128, then wasm-opt -Oz: scripts/build-wasm.sh), enforces
#      its size budget, and builds the kernel-check module and the scalar (no SIMD) module;
#   2. Node: the SIMD128 kernels against the portable ones bit for bit (kernels.test.mjs), the
#      ES module against the host for every test vector (mvc-wasm/js/test/), the scalar module
#      against the host (selftest.test.mjs), and the times of both modules against native;
#   3. the web page in headless Chromium (puppeteer-core, `npm ci` in examples/web): the
#      numbers it prints against `mvc infer` natively, and a screenshot, target/web/page.png.
# Writes target/web/summary.md. Fails (non-zero) on any difference or a broken budget.
#
# Needs: node >= 20 and npm, chromium (Debian's; CHROMIUM=path otherwise), wasm-opt
# (Debian's binaryen), the wasm32-unknown-unknown target.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=$root/target/web
vectors=$root/target/selftest
mvc=$root/target/release/mvc
# The release module without weights must stay within this many bytes: issue 15's 64 KB
# (65,033 B on 2026-12-24; docs/EMBEDDING.md says where the bytes go).
budget=${WASM_BUDGET:-65536}
mkdir -p "$out"
summary=$out/summary.md
: >"$summary.tmp"
step() { printf '\n--- web-check: %s (%s)\n' "$1" "$(date +%T)" >&2; }
die() {
  printf 'web-check: FAIL: %s\n' "$*" >&2
  printf '\n**FAIL**: %s\n' "$*" >>"$summary.tmp"
  mv "$summary.tmp" "$summary"
  exit 1
}
for v in paper trained small tiny; do
  [ -s "$vectors/$v/model.mvc" ] || die "no test vectors in $vectors/$v (run scripts/embed-check.sh first)"
done
[ -x "$mvc" ] || die "no $mvc (run scripts/embed-check.sh first)"
chromium=${CHROMIUM:-$(command -v chromium || true)}
[ -n "$chromium" ] || die "no chromium (apt-get install chromium, or set CHROMIUM)"

# build NAME [cargo args...]: the release module, shrunk by wasm-opt -Oz
# (scripts/build-wasm.sh), as target/web/NAME.wasm.
build() {
  local name=$1
  shift
  "$root/scripts/build-wasm.sh" "$out/$name.wasm" "$@"
}

step "build the modules"
build mvc_wasm
build mvc_wasm_check --features kernel-check
# The scalar module (portable kernels) for engines without SIMD: RUSTFLAGS replaces the
# config's flags.
RUSTFLAGS="-C target-feature=-simd128" build mvc_wasm_scalar
size=$(wc -c <"$out/mvc_wasm.wasm")
scalar_size=$(wc -c <"$out/mvc_wasm_scalar.wasm")
{
  echo "# Web check ($(date -u +%F), $(git rev-parse --short HEAD 2>/dev/null || echo '?'))"
  echo
  echo "Made by \`scripts/web-check.sh\`."
  echo
  echo "- release module (SIMD128, wasm-opt -Oz, no weights): $size bytes (budget $budget)"
  echo "- scalar module (no SIMD): $scalar_size bytes"
} >>"$summary.tmp"
[ "$size" -le "$budget" ] || die "module $size B > budget $budget B"

step "Node: kernels, the ES module, the scalar module"
node_test() { # LOG, then env assignments and node --test arguments
  local log=$out/$1
  shift
  env "$@" >"$log" 2>&1 || {
    cat "$log" >&2
    die "node test failed: see ${log#"$root"/}"
  }
}
all=$vectors/paper:$vectors/trained:$vectors/small:$vectors/tiny
node_test kernels.txt MVC_WASM_CHECK="$out/mvc_wasm_check.wasm" MVC_WASM_SIMD=1 \
  node --test mvc-wasm/test/kernels.test.mjs
node_test js.txt MVC_WASM="$out/mvc_wasm.wasm" MVC_VECTORS="$all" node --test mvc-wasm/js/test/
# Fresh native times just before the Node ones (the machine may be shared).
nice "$mvc" selftest --vectors "$vectors/paper" --repeat 20 >"$out/native.txt"
node_test simd.txt MVC_WASM="$out/mvc_wasm.wasm" MVC_VECTORS="$vectors/paper" \
  node --test mvc-wasm/test/selftest.test.mjs
node_test scalar.txt MVC_WASM="$out/mvc_wasm_scalar.wasm" MVC_VECTORS="$all" \
  node --test mvc-wasm/test/selftest.test.mjs
{
  echo
  echo "Node: the SIMD128 kernels equal the portable ones; the ES module (predictShape, predictPose,"
  echo "score, refine) and the scalar module equal the host bit for bit for every test vector."
  echo "Times (paper int8, medians: Node of 20 calls after 5 warm-up calls, native of 20, \`mvc selftest\`):"
  echo
  sed -n 's|^# '"$vectors"'/\(paper: shape int8 in Node .*\)|- SIMD128: \1|p' "$out/simd.txt"
  sed -n 's|^# '"$vectors"'/\(paper: shape int8 in Node .*\)|- scalar: \1|p' "$out/scalar.txt"
} >>"$summary.tmp"

step "the web page in headless Chromium"
(cd examples/web && { [ -d node_modules/puppeteer-core ] && [ node_modules/.package-lock.json -nt package-lock.json ] ||
  npm ci --no-audit --no-fund --loglevel=error; })
node_test browser.txt MVC="$mvc" MVC_WASM="$out/mvc_wasm.wasm" MVC_MODEL="$root/examples/web/models/car.mvc" \
  CHROMIUM="$chromium" SCREENSHOT="$out/page.png" node --test examples/web/test/
[ -s "$out/page.png" ] || die "no screenshot"
{
  echo
  echo "Browser ($("$chromium" --version 2>/dev/null | head -1)): the page's numbers equal \`mvc infer\`'s"
  echo "for the 3 bundled images; screenshot target/web/page.png."
  sed -n 's|^# screenshot: .*; page: \(.*\)|- page: \1|p' "$out/browser.txt"
} >>"$summary.tmp"

mv "$summary.tmp" "$summary"
cat "$summary"
echo "web-check: all checks passed; summary in ${summary#"$root"/}" >&2

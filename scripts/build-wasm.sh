#!/usr/bin/env bash
# build-wasm.sh - builds mvc-wasm (release) and shrinks it with binaryen's wasm-opt -Oz: the
# module the web page, the ES module's tests and the size budget use (docs/EMBEDDING.md,
# "wasm"). wasm-opt takes 7-9% off the code LLVM makes, at no measurable cost in time.
#
#   scripts/build-wasm.sh OUT.wasm [cargo build args...]   (e.g. --features kernel-check)
#
# CARGO_TARGET_DIR, if set, is taken relative to the repository. WASM_PROFILE=size builds cargo's `size` profile instead of `release`. RUSTFLAGS, if set, replaces mvc-wasm/.cargo/config.toml's flags (the scalar module:
# RUSTFLAGS="-C target-feature=-simd128"). Without wasm-opt on PATH (Debian: apt-get install
# binaryen) it fails, unless WASM_OPT=skip (then OUT is cargo's module as it is).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=$1
shift
target_dir=${CARGO_TARGET_DIR:-$root/mvc-wasm/target}
case $target_dir in /*) ;; *) target_dir=$root/$target_dir ;; esac
profile=${WASM_PROFILE:-release}
(cd mvc-wasm && CARGO_TARGET_DIR=$target_dir nice cargo build --profile "$profile" -q "$@")
built=$target_dir/wasm32-unknown-unknown/$profile/mvc_wasm.wasm
if [ "${WASM_OPT:-}" = skip ]; then
  cp "$built" "$out"
  exit 0
fi
command -v wasm-opt >/dev/null || {
  echo "build-wasm: no wasm-opt (apt-get install binaryen, or WASM_OPT=skip for cargo's module)" >&2
  exit 1
}
# The features Rust's wasm32-unknown-unknown target emits, and SIMD128 unless the build
# turned it off (so that wasm-opt never adds an instruction the build did not allow).
features=(--enable-bulk-memory --enable-sign-ext --enable-mutable-globals
  --enable-nontrapping-float-to-int --enable-multivalue --enable-reference-types)
[[ ${RUSTFLAGS:-} == *-simd128* ]] || features+=(--enable-simd)
wasm-opt -Oz "${features[@]}" "$built" -o "$out"

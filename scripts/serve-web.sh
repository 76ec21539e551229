#!/usr/bin/env bash
# serve-web.sh - builds the wasm module, copies it and a model blob next to the web page
# (examples/web/assets/) and serves the page at http://127.0.0.1:PORT/examples/web/.
#
#   scripts/serve-web.sh [MODEL.mvc] [PORT]
#
# MODEL defaults to the embed check's trained test model (target/selftest/trained/model.mvc)
# if it exists, else a random-init paper-size int8 blob made with `mvc export` (its voxels
# are noise: pass a blob exported from a trained run, `mvc export --run RUN --format int8`).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
model=${1:-}
port=${2:-8000}
mkdir -p examples/web/assets
# The module as the checks build it (cargo, then wasm-opt -Oz); without binaryen, cargo's
# module as it is (the same outputs, about 10% more bytes).
command -v wasm-opt >/dev/null || {
  echo "serve-web: no wasm-opt (apt-get install binaryen): serving the module unshrunk" >&2
  export WASM_OPT=skip
}
scripts/build-wasm.sh examples/web/assets/mvc_wasm.wasm
if [ -z "$model" ]; then
  model=$root/target/selftest/trained/model.mvc
  if [ ! -s "$model" ]; then
    model=$root/examples/web/assets/random-paper.mvc
    [ -s "$model" ] || cargo run --release -q -p mvc-train --bin mvc -- export --random-init 1 \
      --size paper --format int8 --out "$model" >/dev/null
  fi
fi
[ "$model" -ef examples/web/assets/model.mvc ] || cp "$model" examples/web/assets/model.mvc
exec node examples/web/serve.mjs "$port"

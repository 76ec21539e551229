#!/usr/bin/env bash
# serve-web.sh - builds the wasm module, copies it and a model blob next to the web page
# (examples/web/assets/) and serves the page at http://127.0.0.1:PORT/examples/web/.
#
#   scripts/serve-web.sh [MODEL.mvc] [PORT]
#
# MODEL defaults to examples/web/models/car.mvc, the int8 model `mvc demo` trains (600
# procedural cars, no shape or pose labels; the bundled images are test renders it never saw).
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
model=${model:-$root/examples/web/models/car.mvc}
[ "$model" -ef examples/web/assets/model.mvc ] || cp "$model" examples/web/assets/model.mvc
exec node examples/web/serve.mjs "$port"

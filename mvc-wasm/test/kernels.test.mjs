// The int8 kernels the module was built with (SIMD128, or the portable ones in a scalar build)
// against the portable kernels, bit for bit, inside the engine (mvc_infer::kernels::check):
// needs a module built with the `kernel-check` feature.
//
//   MVC_WASM_CHECK=path/to/mvc_wasm.wasm [MVC_WASM_SIMD=1|0] node --test mvc-wasm/test/kernels.test.mjs
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';

const path = process.env.MVC_WASM_CHECK;

test('the selected int8 kernels equal the portable ones bit for bit', { skip: !path && 'MVC_WASM_CHECK not set' }, async () => {
  const { instance } = await WebAssembly.instantiate(readFileSync(path), {});
  const ex = instance.exports;
  assert.equal(typeof ex.kernel_check, 'function', 'build the module with --features kernel-check');
  if (process.env.MVC_WASM_SIMD !== undefined) assert.equal(ex.simd(), Number(process.env.MVC_WASM_SIMD));
  for (const seed of [1, 7, 12345, 0xdeadbeef]) {
    assert.equal(ex.kernel_check(seed, 300), 0, `seed ${seed}: outputs differ from the portable kernels`);
  }
});

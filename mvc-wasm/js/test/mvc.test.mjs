// The ES module against the host (mvc-infer natively, `mvc selftest`), bit for bit: for each
// test-vector folder (model.mvc, image.rgb, depth.u16 and the host's occupancy.u8, pose.f32,
// expected.txt), predictShape, predictPose, score and refine must give the host's outputs.
//
//   MVC_WASM=path/to/mvc_wasm.wasm MVC_VECTORS=dir1:dir2 node --test mvc-wasm/js/test/
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { load, toRgb, simdSupported, Mvc } from '../index.js';

const wasm = process.env.MVC_WASM;
const dirs = (process.env.MVC_VECTORS ?? '').split(':').filter(Boolean);
if (!wasm || dirs.length === 0) {
  throw new Error('set MVC_WASM (the module) and MVC_VECTORS (test-vector folders, ":"-separated)');
}

/** RGBA bytes (alpha 255) from interleaved RGB. */
function rgbaOf(rgb) {
  const out = new Uint8Array((rgb.length / 3) * 4);
  for (let i = 0, j = 0; i < rgb.length; i += 3, j += 4) {
    out[j] = rgb[i];
    out[j + 1] = rgb[i + 1];
    out[j + 2] = rgb[i + 2];
    out[j + 3] = 255;
  }
  return out;
}

function expected(dir, prefix) {
  const line = readFileSync(join(dir, 'expected.txt'), 'utf8')
    .split('\n')
    .find((l) => l.startsWith(prefix));
  assert.ok(line, `expected.txt has '${prefix}'`);
  return line.slice(prefix.length).trim().split(' ');
}

const f32Bits = (values) => Array.from(new Uint32Array(Float32Array.from(values).buffer));

for (const dir of dirs) {
  test(`the ES module matches the host bit for bit: ${dir}`, async () => {
    const mvc = await load({ wasm, model: join(dir, 'model.mvc') });
    assert.ok(mvc instanceof Mvc);
    const rgb = readFileSync(join(dir, 'image.rgb'));
    const s = mvc.imageSize;
    assert.equal(rgb.length, s * s * 3);
    const rgba = rgbaOf(rgb);

    const shape = mvc.predictShape(rgba, s, s);
    assert.equal(shape.gridSize, mvc.gridSize);
    assert.ok(shape.ms >= 0);
    assert.equal(Buffer.compare(Buffer.from(shape.occupancy), readFileSync(join(dir, 'occupancy.u8'))), 0);

    const pose = mvc.predictPose(rgba, s, s);
    assert.equal(pose.hypotheses.length, mvc.hypotheses);
    const host = readFileSync(join(dir, 'pose.f32'));
    const hostBits = Array.from(new Uint32Array(host.buffer, host.byteOffset, host.length / 4));
    const ours = pose.hypotheses.flatMap((h) => [h.azimuth, h.elevation, h.probability]).concat(pose.translation);
    assert.deepEqual(f32Bits(ours), hostBits, 'pose differs from the host');
    assert.equal(pose.azimuth, pose.hypotheses[pose.best].azimuth);

    const d = readFileSync(join(dir, 'depth.u16'));
    const depth = new Uint16Array(d.buffer.slice(d.byteOffset, d.byteOffset + d.length));
    const score = mvc.score(shape.occupancy, depth, pose);
    assert.equal(score.lossQ16, Number(expected(dir, 'value consistency_q16')[0]));
    assert.equal(score.loss, score.lossQ16 / 65536);

    // The host's self-test refines for 3 steps from the most probable hypothesis.
    const r = mvc.refine(shape.occupancy, depth, pose, { steps: 3 });
    const [, accepted, , initial, , loss] = expected(dir, 'value refine');
    const micro = (v) => Math.trunc(Math.fround(v * 1e6));
    assert.equal(r.accepted, Number(accepted));
    assert.equal(micro(r.initialLoss), Number(initial));
    assert.equal(micro(r.loss), Number(loss));
    assert.equal(r.rotation.length, 4);
    assert.ok(r.loss <= r.initialLoss);
  });
}

test('resampling: a 2x image averages back to the network input', async () => {
  const rgb = readFileSync(join(dirs[0], 'image.rgb'));
  const s = Math.round(Math.sqrt(rgb.length / 3));
  const big = new Uint8Array(4 * s * s * 4);
  for (let y = 0; y < 2 * s; y++) {
    for (let x = 0; x < 2 * s; x++) {
      const i = 3 * ((y >> 1) * s + (x >> 1));
      big.set([rgb[i], rgb[i + 1], rgb[i + 2], 0], 4 * (y * 2 * s + x));
    }
  }
  assert.deepEqual(toRgb(big, 2 * s, 2 * s, s), new Uint8Array(rgb));
  // A 3x2 image to 2x2: the averages of the pixels under each output pixel, rounded.
  const small = Uint8Array.from([0, 0, 0, 9, 10, 0, 0, 9, 20, 0, 0, 9, 1, 0, 0, 9, 2, 0, 0, 9, 4, 0, 0, 9]);
  assert.deepEqual(Array.from(toRgb(small, 3, 2, 2)).filter((_, i) => i % 3 === 0), [0, 15, 1, 3]);
  assert.throws(() => toRgb(new Uint8Array(10), 2, 2, 2), /image: 10 bytes/);
});

test('errors are thrown as Error with the Rust message', async () => {
  const blob = readFileSync(join(dirs[0], 'model.mvc'));
  const corrupt = Uint8Array.from(blob);
  corrupt[corrupt.length >> 1] ^= 0x40;
  await assert.rejects(load({ wasm, model: corrupt }), (e) => e instanceof Error && /checksum|CRC/i.test(e.message));
  const f32 = new URL('../../../fuzz/seeds/tiny-f32.mvc', import.meta.url);
  await assert.rejects(load({ wasm, model: f32 }), /precision/i);
  await assert.rejects(load({ wasm, model: 'no/such/model.mvc' }), /ENOENT/);

  const mvc = await load({ wasm, model: blob });
  const s = mvc.imageSize;
  assert.throws(() => mvc.predictShape(new Uint8Array(7), s, s), /image: 7 bytes/);
  const occ = new Uint8Array(mvc.gridSize ** 3);
  const pose = { azimuth: 0, elevation: 0, translation: [0, 0, 0] };
  // A depth image of the wrong size: the Rust error's message.
  assert.throws(() => mvc.score(occ, new Uint16Array(5), pose), (e) => e instanceof Error && /observation image has 5 elements/.test(e.message));
  assert.throws(() => mvc.score(new Uint8Array(3), new Uint16Array(5), pose), /occupancy: expected/);
  assert.throws(() => mvc.refine(occ, new Uint16Array(5), { azimuth: 0 }), /pose: expected/);
  assert.throws(
    () => mvc.refine(occ, new Uint16Array(5), { azimuth: NaN, elevation: 0, translation: [0, 0, 0] }),
    (e) => e instanceof Error && e.message.length > 0,
  );
});

test('the engine has SIMD and the declarations cover every export', async () => {
  assert.equal(simdSupported(), true);
  const js = await import('../index.js');
  const dts = readFileSync(new URL('../index.d.ts', import.meta.url), 'utf8');
  for (const name of Object.keys(js)) {
    assert.match(dts, new RegExp(`export (function|class|const) ${name}\\b`), `${name} declared in index.d.ts`);
  }
  for (const method of ['predictShape', 'predictPose', 'score', 'refine']) {
    assert.match(dts, new RegExp(`\\b${method}\\(`), `${method} declared`);
    assert.equal(typeof js.Mvc.prototype[method], 'function');
  }
});

// The wasm module against the host, bit for bit: for each test-vector folder made by
// `mvc selftest` (model.mvc, image.rgb, depth.u16 and the host's occupancy.u8, pose.f32,
// expected.txt), the module's shape, pose and consistency outputs must equal the host's.
// Also times the shape and pose networks in Node against the host's native times (native.txt).
//
//   MVC_WASM=path/to/mvc_wasm.wasm MVC_VECTORS=dir1:dir2 node --test mvc-wasm/test/
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, existsSync } from 'node:fs';
import { join } from 'node:path';

const wasmPath = process.env.MVC_WASM;
const dirs = (process.env.MVC_VECTORS ?? '').split(':').filter(Boolean);
if (!wasmPath || dirs.length === 0) {
  throw new Error('set MVC_WASM (the module) and MVC_VECTORS (test-vector folders, ":"-separated)');
}
const wasmBytes = readFileSync(wasmPath);

async function instantiate() {
  const module = await WebAssembly.compile(wasmBytes);
  assert.deepEqual(WebAssembly.Module.imports(module), [], 'the module must import nothing');
  const { exports } = await WebAssembly.instantiate(module, {});
  return exports;
}

/** Copies bytes into the module's memory; returns the address. */
function put(ex, bytes) {
  const ptr = ex.alloc(bytes.length);
  assert.ok(ptr > 0, `alloc(${bytes.length})`);
  new Uint8Array(ex.memory.buffer, ptr, bytes.length).set(bytes);
  return ptr;
}

function errorMessage(ex) {
  const ptr = ex.alloc(256);
  const n = ex.error_message(ptr, 256);
  return new TextDecoder().decode(new Uint8Array(ex.memory.buffer, ptr, Math.max(n, 0)));
}

function expectedValue(dir, name) {
  const line = readFileSync(join(dir, 'expected.txt'), 'utf8')
    .split('\n')
    .find((l) => l.startsWith(`value ${name} `));
  assert.ok(line, `expected.txt has value ${name}`);
  return Number(line.split(' ')[2]);
}

console.log(`module ${wasmPath}: ${wasmBytes.length} bytes (no weights)`);

for (const dir of dirs) {
  test(`wasm matches the host bit for bit: ${dir}`, async () => {
    const ex = await instantiate();
    const blob = readFileSync(join(dir, 'model.mvc'));
    assert.equal(ex.load_model(put(ex, blob), blob.length), 0, errorMessage(ex));
    const g = ex.grid_size();
    const k = ex.hypotheses();

    const image = readFileSync(join(dir, 'image.rgb'));
    assert.equal(image.length, ex.image_size() ** 2 * 3);
    const imagePtr = put(ex, image);
    const occPtr = ex.alloc(g ** 3);
    assert.equal(ex.shape(imagePtr, image.length, occPtr, g ** 3), 0, errorMessage(ex));
    const occupancy = new Uint8Array(ex.memory.buffer, occPtr, g ** 3);
    const hostOcc = readFileSync(join(dir, 'occupancy.u8'));
    assert.equal(Buffer.compare(Buffer.from(occupancy), hostOcc), 0, 'occupancy differs from the host');

    const poseLen = 3 * k + 3;
    const posePtr = ex.alloc(4 * poseLen);
    assert.equal(ex.pose(imagePtr, image.length, posePtr, 4 * poseLen), poseLen, errorMessage(ex));
    // Copies: a view of the memory is detached when the memory grows (any later alloc).
    const poseBits = Array.from(new Uint32Array(ex.memory.buffer, posePtr, poseLen));
    const pose = Array.from(new Float32Array(ex.memory.buffer, posePtr, poseLen));
    const hostPose = readFileSync(join(dir, 'pose.f32'));
    const hostBits = new Uint32Array(hostPose.buffer, hostPose.byteOffset, hostPose.length / 4);
    assert.deepEqual(poseBits, Array.from(hostBits), 'pose differs from the host');

    // The consistency loss from the most probable hypothesis, as the host's self-test does.
    let best = 0;
    for (let h = 1; h < k; h++) if (pose[3 * h + 2] > pose[3 * best + 2]) best = h;
    const depth = readFileSync(join(dir, 'depth.u16'));
    const depthPtr = put(ex, depth);
    const [az, el] = [pose[3 * best], pose[3 * best + 1]];
    const t = pose.slice(3 * k, 3 * k + 3);
    const q16 = ex.consistency(occPtr, g ** 3, depthPtr, depth.length, az, el, t[0], t[1], t[2]);
    assert.ok(q16 >= 0, errorMessage(ex));
    assert.equal(q16, expectedValue(dir, 'consistency_q16'), 'consistency differs from the host');

    // Time both networks: Node against the host's native build (medians of 20 calls after 5
    // warm-up calls each, so that the engine's optimising tier runs them; native.txt holds
    // medians too).
    const median = (f) => {
      for (let i = 0; i < 5; i++) f();
      const t = [];
      for (let i = 0; i < 20; i++) {
        const t0 = performance.now();
        f();
        t.push(performance.now() - t0);
      }
      return t.sort((a, b) => a - b)[t.length >> 1];
    };
    const ms = median(() => ex.shape(imagePtr, image.length, occPtr, g ** 3));
    const poseMs = median(() => ex.pose(imagePtr, image.length, posePtr, 4 * poseLen));
    const nativeFile = join(dir, 'native.txt');
    const nativeOf = (key) => {
      if (!existsSync(nativeFile)) return NaN;
      const line = readFileSync(nativeFile, 'utf8').split('\n').find((l) => l.startsWith(`${key} `));
      return line ? Number(line.split(' ')[1]) : NaN;
    };
    const [native, nativePose] = [nativeOf('shape_int8_ms'), nativeOf('pose_int8_ms')];
    console.log(
      `${dir}: shape int8 in Node ${ms.toFixed(2)} ms, native ${native.toFixed(2)} ms ` +
        `(${(ms / native).toFixed(2)}x); pose ${poseMs.toFixed(3)} ms, native ${nativePose.toFixed(3)} ms ` +
        `(${(poseMs / nativePose).toFixed(2)}x), arena ${ex.arena_bytes()} bytes`,
    );
  });
}

test('bad calls fail with a reason, not a trap', async () => {
  const ex = await instantiate();
  assert.equal(ex.shape(0, 0, 0, 0), -1);
  assert.match(errorMessage(ex), /no model loaded/);
  const blob = readFileSync(join(dirs[0], 'model.mvc'));
  const corrupt = Buffer.from(blob);
  corrupt[corrupt.length >> 1] ^= 0x40;
  assert.equal(ex.load_model(put(ex, corrupt), corrupt.length), -1);
  assert.match(errorMessage(ex), /checksum|CRC/i);
  const f32Blob = readFileSync(new URL('../../fuzz/seeds/tiny-f32.mvc', import.meta.url));
  assert.equal(ex.load_model(put(ex, f32Blob), f32Blob.length), -1);
  assert.match(errorMessage(ex), /precision/i);
  const ptr = put(ex, blob);
  assert.equal(ex.load_model(ptr, blob.length), 0);
  // An output inside the model, a short image, a misaligned depth buffer.
  const image = put(ex, new Uint8Array(ex.image_size() ** 2 * 3));
  assert.equal(ex.shape(image, ex.image_size() ** 2 * 3, ptr + 64, ex.grid_size() ** 3), -1);
  assert.match(errorMessage(ex), /output/);
  const out = ex.alloc(ex.grid_size() ** 3);
  assert.equal(ex.shape(image, 17, out, ex.grid_size() ** 3), -1);
  assert.match(errorMessage(ex), /image/);
  assert.equal(ex.consistency(out, ex.grid_size() ** 3, out + 1, 2048, 0, 0, 0, 0, 4), -1);
});

// mvc-wasm: shape and pose from one image, in the browser or Node, through the mvc-wasm
// WebAssembly module (mvc-infer compiled for wasm32, int8 models). No dependencies, no
// build step: an ES module over the module's `extern "C"` exports (mvc-wasm/src/lib.rs).
//
//   import { load } from './mvc-wasm/js/index.js';
//   const mvc = await load({ wasm: 'mvc_wasm.wasm', model: 'car.mvc' });
//   const shape = mvc.predictShape(rgba, width, height); // { occupancy, gridSize, ms }
//   const pose = mvc.predictPose(rgba, width, height);   // { hypotheses, best, azimuth, ... }
//
// Every failure of the module throws an Error carrying the Rust error's message.

/** Reads a URL, a path (Node) or bytes into an ArrayBuffer-backed Uint8Array. */
async function bytesOf(source, what) {
  if (source instanceof Uint8Array) return source;
  if (source instanceof ArrayBuffer) return new Uint8Array(source);
  if (ArrayBuffer.isView(source)) {
    return new Uint8Array(source.buffer, source.byteOffset, source.byteLength);
  }
  if (typeof Response !== 'undefined' && source instanceof Response) {
    return new Uint8Array(await source.arrayBuffer());
  }
  if (typeof source === 'string' || source instanceof URL) {
    const isNode = typeof process !== 'undefined' && process.versions?.node;
    let url = null;
    try {
      url = new URL(source, isNode ? undefined : globalThis.location?.href);
    } catch {
      url = null; // a plain path (Node)
    }
    if (isNode && (url === null || url.protocol === 'file:')) {
      const { readFile } = await import('node:fs/promises');
      return new Uint8Array(await readFile(url ?? source));
    }
    const response = await fetch(url ?? source);
    if (!response.ok) throw new Error(`${what}: ${response.status} ${response.statusText} (${source})`);
    return new Uint8Array(await response.arrayBuffer());
  }
  throw new TypeError(`${what}: expected bytes, a URL or a path`);
}

/**
 * The network input from an RGBA image: `size x size` interleaved RGB bytes. The alpha
 * channel is ignored. An image of another size is resampled by averaging the source pixels
 * under each output pixel (integer arithmetic, so every platform gives the same bytes;
 * upscaling picks the nearest pixel).
 */
export function toRgb(rgba, width, height, size) {
  if (!Number.isInteger(width) || !Number.isInteger(height) || width <= 0 || height <= 0) {
    throw new Error(`image: bad size ${width}x${height}`);
  }
  if (!(rgba instanceof Uint8Array || rgba instanceof Uint8ClampedArray)) {
    throw new TypeError('image: expected a Uint8Array or Uint8ClampedArray of RGBA bytes');
  }
  if (rgba.length !== width * height * 4) {
    throw new Error(`image: ${rgba.length} bytes for ${width}x${height} RGBA (expected ${width * height * 4})`);
  }
  const out = new Uint8Array(size * size * 3);
  for (let oy = 0; oy < size; oy++) {
    const y0 = Math.floor((oy * height) / size);
    const y1 = Math.max(y0 + 1, Math.floor(((oy + 1) * height) / size));
    for (let ox = 0; ox < size; ox++) {
      const x0 = Math.floor((ox * width) / size);
      const x1 = Math.max(x0 + 1, Math.floor(((ox + 1) * width) / size));
      let r = 0;
      let g = 0;
      let b = 0;
      for (let y = y0; y < y1; y++) {
        for (let x = x0; x < x1; x++) {
          const i = 4 * (y * width + x);
          r += rgba[i];
          g += rgba[i + 1];
          b += rgba[i + 2];
        }
      }
      const n = (y1 - y0) * (x1 - x0);
      const o = 3 * (oy * size + ox);
      out[o] = Math.floor((r + (n >> 1)) / n);
      out[o + 1] = Math.floor((g + (n >> 1)) / n);
      out[o + 2] = Math.floor((b + (n >> 1)) / n);
    }
  }
  return out;
}

/** Whether this engine runs WebAssembly SIMD (v128); the module needs it. */
export function simdSupported() {
  // A function returning a v128 constant: (func (result v128) v128.const i32x4 0 0 0 0).
  const probe = new Uint8Array([
    0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 22, 1, 20, 0, 253, 12,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 11,
  ]);
  return WebAssembly.validate(probe);
}

/** A loaded model: the functions below, over one instance of the module. */
export class Mvc {
  #ex;
  #buffers = new Map();

  /** Use `load`. */
  constructor(exports) {
    this.#ex = exports;
    /** The network's input side (pixels). */
    this.imageSize = this.#check(exports.image_size());
    /** The occupancy grid's side (voxels). */
    this.gridSize = this.#check(exports.grid_size());
    /** Pose hypotheses. */
    this.hypotheses = this.#check(exports.hypotheses());
    /** Bytes of the model's arena (the module's working memory). */
    this.arenaBytes = this.#check(exports.arena_bytes());
  }

  /** Throws the module's last error when `code` is negative; returns `code`. */
  #check(code) {
    if (code >= 0) return code;
    const ex = this.#ex;
    const [ptr, len] = this.#buffer('error', 512);
    const n = ex.error_message(ptr, len);
    const message = n > 0 ? new TextDecoder().decode(new Uint8Array(ex.memory.buffer, ptr, n)) : 'unknown error';
    throw new Error(message);
  }

  /** A reusable buffer of at least `len` bytes in the module's memory: `[ptr, len]`. */
  #buffer(name, len) {
    const have = this.#buffers.get(name);
    if (have && have[1] >= len) return [have[0], len];
    const ptr = this.#ex.alloc(Math.max(len, 1));
    if (!ptr) throw new Error(`out of memory (${name}: ${len} bytes)`);
    this.#buffers.set(name, [ptr, Math.max(len, 1)]);
    return [ptr, len];
  }

  /** Copies `bytes` into buffer `name`: `[ptr, len]`. */
  #put(name, bytes) {
    const [ptr, len] = this.#buffer(name, bytes.byteLength);
    new Uint8Array(this.#ex.memory.buffer, ptr, len).set(
      new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.byteLength),
    );
    return [ptr, len];
  }

  #image(rgba, width, height) {
    return this.#put('image', toRgb(rgba, width, height, this.imageSize));
  }

  #grid(occupancy) {
    const n = this.gridSize ** 3;
    if (!(occupancy instanceof Uint8Array) || occupancy.length !== n) {
      throw new Error(`occupancy: expected a Uint8Array of ${n} bytes (${this.gridSize}^3)`);
    }
    return this.#put('occupancy', occupancy);
  }

  #depth(depth) {
    if (!(depth instanceof Uint16Array)) {
      throw new TypeError('depth: expected a Uint16Array (thousandths of a grid unit)');
    }
    return this.#put('depth', depth);
  }

  /**
   * The shape network on an RGBA image: `occupancy` holds `gridSize^3` bytes, `[z][y][x]`,
   * 255 = occupied.
   */
  predictShape(rgba, width, height) {
    const [ip, il] = this.#image(rgba, width, height);
    const n = this.gridSize ** 3;
    const [op] = this.#buffer('shape', n);
    const t0 = performance.now();
    this.#check(this.#ex.shape(ip, il, op, n));
    const ms = performance.now() - t0;
    return { occupancy: new Uint8Array(this.#ex.memory.buffer, op, n).slice(), gridSize: this.gridSize, ms };
  }

  /**
   * The pose network on an RGBA image: every hypothesis (azimuth and elevation in radians,
   * probability), the most probable one's index and angles, and the translation.
   */
  predictPose(rgba, width, height) {
    const [ip, il] = this.#image(rgba, width, height);
    const floats = 3 * this.hypotheses + 3;
    const [pp] = this.#buffer('pose', 4 * floats);
    const t0 = performance.now();
    const n = this.#check(this.#ex.pose(ip, il, pp, 4 * floats));
    const ms = performance.now() - t0;
    const v = Array.from(new Float32Array(this.#ex.memory.buffer, pp, n));
    const hypotheses = [];
    for (let h = 0; h < this.hypotheses; h++) {
      hypotheses.push({ azimuth: v[3 * h], elevation: v[3 * h + 1], probability: v[3 * h + 2] });
    }
    let best = 0;
    for (let h = 1; h < hypotheses.length; h++) {
      if (hypotheses[h].probability > hypotheses[best].probability) best = h;
    }
    const k = 3 * this.hypotheses;
    return {
      hypotheses,
      best,
      azimuth: hypotheses[best].azimuth,
      elevation: hypotheses[best].elevation,
      translation: [v[k], v[k + 1], v[k + 2]],
      ms,
    };
  }

  /**
   * The consistency loss of an occupancy grid seen from `pose` (`{ azimuth, elevation,
   * translation }`) against a depth image (`Uint16Array`, thousandths of a grid unit, the
   * model's camera), in fixed point: `lossQ16` (65536 = 1) and `loss` (its value).
   */
  score(occupancy, depth, pose) {
    const [op, ol] = this.#grid(occupancy);
    const [dp, dl] = this.#depth(depth);
    const [tx, ty, tz] = translationOf(pose);
    const t0 = performance.now();
    const q16 = this.#check(this.#ex.consistency(op, ol, dp, dl, pose.azimuth, pose.elevation, tx, ty, tz));
    return { lossQ16: q16, loss: q16 / 65536, ms: performance.now() - t0 };
  }

  /**
   * Gradient steps on `pose` (`{ azimuth, elevation, translation }`) against a depth image:
   * the refined pose (angles, rotation quaternion `[w, x, y, z]`, translation), the losses
   * before and after, and how many steps lowered the loss. `options.steps` defaults to 10.
   */
  refine(occupancy, depth, pose, options = {}) {
    const steps = options.steps ?? 10;
    if (!Number.isInteger(steps) || steps < 0) throw new Error(`refine: bad steps ${steps}`);
    const [op, ol] = this.#grid(occupancy);
    const [dp, dl] = this.#depth(depth);
    const [tx, ty, tz] = translationOf(pose);
    const [rp] = this.#buffer('refined', 48);
    const t0 = performance.now();
    this.#check(this.#ex.refine(op, ol, dp, dl, pose.azimuth, pose.elevation, tx, ty, tz, steps, rp, 48));
    const ms = performance.now() - t0;
    const v = Array.from(new Float32Array(this.#ex.memory.buffer, rp, 12));
    return {
      rotation: v.slice(0, 4),
      translation: v.slice(4, 7),
      azimuth: v[7],
      elevation: v[8],
      initialLoss: v[9],
      loss: v[10],
      accepted: v[11],
      ms,
    };
  }
}

function translationOf(pose) {
  const t = pose?.translation;
  if (!t || t.length !== 3 || typeof pose.azimuth !== 'number' || typeof pose.elevation !== 'number') {
    throw new TypeError('pose: expected { azimuth, elevation, translation: [x, y, z] }');
  }
  return t;
}

/**
 * Instantiates the module and loads a model blob (an int8 `.mvc` file from `mvc export
 * --format int8`). `wasm` and `model`: bytes, a Response, a URL or (in Node) a path.
 */
export async function load({ wasm, model }) {
  const [wasmBytes, blob] = await Promise.all([bytesOf(wasm, 'wasm'), bytesOf(model, 'model')]);
  const { instance } = await WebAssembly.instantiate(wasmBytes, {});
  const ex = instance.exports;
  const ptr = ex.alloc(blob.length);
  if (!ptr) throw new Error(`out of memory (model: ${blob.length} bytes)`);
  new Uint8Array(ex.memory.buffer, ptr, blob.length).set(blob);
  if (ex.load_model(ptr, blob.length) < 0) {
    const p = ex.alloc(512);
    const n = ex.error_message(p, 512);
    throw new Error(new TextDecoder().decode(new Uint8Array(ex.memory.buffer, p, Math.max(n, 0))));
  }
  return new Mvc(ex);
}

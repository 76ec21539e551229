// wasm-ab.mjs - times mvc-wasm modules against each other in Node, interleaved, for A/B
// comparisons on a shared machine (docs/EMBEDDING.md, "wasm"): per round and module, 10 shape
// and 100 pose calls of a test-vector folder (scripts/embed-check.sh makes them); prints the
// fastest, the 10th percentile and the median of each. REFINE=1 also times 2 refine calls
// (5 steps) per round.
//
//   node scripts/wasm-ab.mjs target/selftest/paper ROUNDS a.wasm b.wasm [...]
import { readFileSync } from 'node:fs';
import { join } from 'node:path';

const [dir, roundsArg, ...mods] = process.argv.slice(2);
const rounds = Number(roundsArg);
if (!dir || !(rounds > 0) || mods.length === 0) {
  throw new Error('usage: node scripts/wasm-ab.mjs VECTORS_DIR ROUNDS a.wasm [b.wasm ...]');
}
const blob = readFileSync(join(dir, 'model.mvc'));
const image = readFileSync(join(dir, 'image.rgb'));
const depth = readFileSync(join(dir, 'depth.u16'));
const put = (ex, bytes) => {
  const p = ex.alloc(bytes.length);
  new Uint8Array(ex.memory.buffer, p, bytes.length).set(bytes);
  return p;
};
const runs = [];
for (const path of mods) {
  const { instance } = await WebAssembly.instantiate(readFileSync(path), {});
  const ex = instance.exports;
  if (ex.load_model(put(ex, blob), blob.length) !== 0) throw new Error(`${path}: load_model failed`);
  const g = ex.grid_size();
  const n = 3 * ex.hypotheses() + 3;
  const [img, occ, pose, dep, out] = [put(ex, image), ex.alloc(g ** 3), ex.alloc(4 * n), put(ex, depth), ex.alloc(48)];
  runs.push({
    path,
    shape: () => ex.shape(img, image.length, occ, g ** 3),
    pose: () => ex.pose(img, image.length, pose, 4 * n),
    refine: () => ex.refine(occ, g ** 3, dep, depth.length, 0.5, 0.2, 0, 0, 4, 5, out, 48),
    t: { shape: [], pose: [], refine: [] },
  });
}
const time = (f, n) => {
  const t = [];
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    f();
    t.push(performance.now() - t0);
  }
  return t;
};
for (const r of runs) {
  time(r.shape, 5);
  time(r.pose, 50);
  time(r.refine, 2);
}
for (let i = 0; i < rounds; i++) {
  for (const r of runs) {
    r.t.shape.push(...time(r.shape, 10));
    r.t.pose.push(...time(r.pose, 100));
    if (process.env.REFINE) r.t.refine.push(...time(r.refine, 2));
  }
}
const stats = (a) => {
  const s = [...a].sort((x, y) => x - y);
  const at = (q) => s[Math.floor(q * (s.length - 1))].toFixed(3);
  return `fastest ${at(0)} p10 ${at(0.1)} median ${at(0.5)} ms`;
};
for (const r of runs) {
  const refine = process.env.REFINE ? ` | refine ${stats(r.t.refine)}` : '';
  console.log(`${r.path}: shape ${stats(r.t.shape)} | pose ${stats(r.t.pose)}${refine}`);
}

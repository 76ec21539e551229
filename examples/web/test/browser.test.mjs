// The web page in a real headless browser (the system Chromium, driven by puppeteer-core over
// the DevTools protocol): for each bundled image, loads the page, waits for both networks, and
// checks the numbers it prints against the host's (`mvc infer --json`, mvc-infer natively):
// the occupancy grid (FNV-1a of its bytes), every hypothesis (azimuth, elevation,
// probability: the same f32), the best hypothesis and the translation. Saves a screenshot.
//
//   MVC=target/release/mvc MVC_WASM=.../mvc_wasm.wasm MVC_MODEL=model.mvc \
//     [CHROMIUM=/usr/bin/chromium] [SCREENSHOT=target/web/page.png] node --test examples/web/test/
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { copyFileSync, mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import puppeteer from 'puppeteer-core';
import { serve } from '../serve.mjs';

const web = fileURLToPath(new URL('..', import.meta.url));
const { MVC, MVC_WASM, MVC_MODEL } = process.env;
if (!MVC || !MVC_WASM || !MVC_MODEL) throw new Error('set MVC (the host binary), MVC_WASM and MVC_MODEL');
const chromium = process.env.CHROMIUM ?? '/usr/bin/chromium';
const screenshot = process.env.SCREENSHOT ?? join(web, '../../target/web/page.png');
const images = ['images/car_00001_1.png', 'images/car_00006_2.png', 'images/car_00011_0.png'];

let server;
let browser;
let base;
const scratch = mkdtempSync(join(tmpdir(), 'mvc-web-'));

before(async () => {
  mkdirSync(join(web, 'assets'), { recursive: true });
  copyFileSync(MVC_WASM, join(web, 'assets/mvc_wasm.wasm'));
  copyFileSync(MVC_MODEL, join(web, 'assets/model.mvc'));
  server = await serve(0);
  base = `http://127.0.0.1:${server.address().port}/examples/web/`;
  browser = await puppeteer.launch({
    executablePath: chromium,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
  });
});

after(async () => {
  await browser?.close();
  server?.close();
  rmSync(scratch, { recursive: true, force: true });
});

/** The host's outputs for an image: `mvc infer --json` and the occupancy bytes. */
function host(image) {
  const out = join(scratch, image.replace(/\W/g, '_'));
  const json = JSON.parse(
    execFileSync(MVC, ['infer', '--model', MVC_MODEL, '--image', join(web, image), '--out', out, '--json'], {
      encoding: 'utf8',
    }),
  );
  // voxels.npy: a '<f4' array of occupancy bytes / 255.
  const npy = readFileSync(join(out, 'voxels.npy'));
  const header = 10 + npy.readUInt16LE(8);
  assert.match(npy.toString('latin1', 10, header), /'descr': '<f4'/);
  const f = new Float32Array(npy.buffer.slice(npy.byteOffset + header, npy.byteOffset + npy.length));
  const bytes = Uint8Array.from(f, (v) => Math.min(255, Math.max(0, Math.round(v * 255))));
  let h = 0x811c9dc5;
  for (const b of bytes) h = Math.imul(h ^ b, 0x01000193) >>> 0;
  return { json, fnv: h.toString(16).padStart(8, '0'), occupied: bytes.reduce((n, v) => n + (v >= 128), 0) };
}

/** f32 degrees as Rust's `f32::to_degrees` gives them. */
const degrees = (radians) => Math.fround(radians * Math.fround(180 / Math.PI));

for (const image of images) {
  test(`the page's numbers equal the host's: ${image}`, async () => {
    const page = await browser.newPage();
    const errors = [];
    page.on('pageerror', (e) => errors.push(e.message));
    await page.goto(`${base}?image=${encodeURIComponent(image)}`);
    await page.waitForFunction(() => document.body.dataset.done || document.body.dataset.error, { timeout: 60000 });
    const failed = await page.evaluate(() => document.body.dataset.error);
    assert.equal(failed, undefined, `the page failed: ${failed}`);
    assert.deepEqual(errors, []);
    const got = JSON.parse(await page.$eval('#numbers', (e) => e.textContent));
    const want = host(image);
    assert.equal(got.image, image);
    assert.equal(got.occupancy_fnv1a, want.fnv, 'occupancy differs from the host');
    assert.equal(got.occupied, want.occupied);
    assert.equal(got.best, want.json.best);
    assert.equal(got.hypotheses.length, want.json.hypotheses.length);
    got.hypotheses.forEach((h, i) => {
      const w = want.json.hypotheses[i];
      assert.equal(h.probability, Math.fround(w.probability), `hypothesis ${i} probability`);
      assert.equal(degrees(h.azimuth), Math.fround(w.azimuth_deg), `hypothesis ${i} azimuth`);
      assert.equal(degrees(h.elevation), Math.fround(w.elevation_deg), `hypothesis ${i} elevation`);
    });
    assert.deepEqual(got.translation, want.json.pose.translation.map(Math.fround));
    assert.ok(got.shape_ms > 0 && got.pose_ms > 0);
    const times = await page.$eval('#times', (e) => e.textContent);
    assert.match(times, /shape network [\d.]+ ms, pose network [\d.]+ ms/);
    if (image === images[0]) {
      mkdirSync(dirname(screenshot), { recursive: true });
      await page.setViewport({ width: 1040, height: 760 });
      await page.screenshot({ path: screenshot, fullPage: true });
      console.log(`screenshot: ${screenshot}; page: ${times}`);
    }
    await page.close();
  });
}

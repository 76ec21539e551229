// The page: loads mvc-wasm and a model, runs both networks on a picked image, draws the
// voxels from a turntable of views, the predicted camera, the hypotheses and the times, and
// prints every number (for the browser test, examples/web/test/).
import { load } from '../../mvc-wasm/js/index.js';

const params = new URLSearchParams(location.search);
const WASM = params.get('wasm') ?? 'assets/mvc_wasm.wasm';
const MODEL = params.get('model') ?? 'assets/model.mvc';
const BUNDLED = ['images/car_00001_1.png', 'images/car_00006_2.png', 'images/car_00011_0.png'];
const VIEWS = 6;
const ELEVATION = (25 * Math.PI) / 180;

const $ = (id) => document.getElementById(id);
const status = (text, error = false) => {
  $('status').textContent = text;
  $('status').className = error ? 'error' : '';
};

/** RGBA bytes of an image file or URL, decoded without colour conversion. */
async function rgbaOf(blob) {
  const bitmap = await createImageBitmap(blob, { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
  const c = new OffscreenCanvas(bitmap.width, bitmap.height);
  const ctx = c.getContext('2d', { colorSpace: 'srgb' });
  ctx.drawImage(bitmap, 0, 0);
  const data = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
  return { rgba: new Uint8Array(data.buffer), width: bitmap.width, height: bitmap.height, bitmap };
}

/** The camera rotation of (azimuth, elevation), as mvc-infer's Quat::from_azimuth_elevation. */
function rotation(az, el) {
  const [sa, ca, se, ce] = [Math.sin(az / 2), Math.cos(az / 2), Math.sin(el / 2), Math.cos(el / 2)];
  const [w, x, y, z] = [ca * se, ca * ce, sa * se, -sa * ce];
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
}

/** The camera centre in the shape frame: -R^T t. */
function cameraCentre(az, el, t) {
  const r = rotation(az, el);
  return [0, 1, 2].map((j) => -(r[0][j] * t[0] + r[1][j] * t[1] + r[2][j] * t[2]));
}

/** An orthographic view turned by `az` about the vertical (y) axis and tilted by `el`. */
function viewer(az, el) {
  const [ca, sa, ce, se] = [Math.cos(az), Math.sin(az), Math.cos(el), Math.sin(el)];
  return ([x, y, z]) => {
    const x1 = ca * x - sa * z;
    const z1 = sa * x + ca * z;
    // screen x, screen y (up), depth (larger = nearer the viewer)
    return [x1, ce * y - se * z1, se * y + ce * z1];
  };
}

/** Draws the occupied voxels (occupancy >= threshold) from VIEWS azimuths. */
function drawVoxels(occupancy, g, threshold) {
  const canvas = $('voxels');
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  const cut = Math.round(threshold * 255);
  const at = (x, y, z) => x >= 0 && y >= 0 && z >= 0 && x < g && y < g && z < g && occupancy[(z * g + y) * g + x] >= cut;
  const cells = [];
  for (let z = 0; z < g; z++) {
    for (let y = 0; y < g; y++) {
      for (let x = 0; x < g; x++) {
        if (!at(x, y, z)) continue;
        // Surface cells only (an empty face neighbour).
        if (at(x - 1, y, z) && at(x + 1, y, z) && at(x, y - 1, z) && at(x, y + 1, z) && at(x, y, z - 1) && at(x, y, z + 1)) continue;
        const c = (i) => (2 * i) / (g - 1) - 1;
        cells.push([c(x), c(y), c(z)]);
      }
    }
  }
  const w = canvas.width / VIEWS;
  const scale = w * 0.3;
  const px = Math.max(2, scale * (2 / g) * 1.15);
  for (let v = 0; v < VIEWS; v++) {
    const view = viewer((2 * Math.PI * v) / VIEWS, ELEVATION);
    const pts = cells.map(view).sort((a, b) => a[2] - b[2]);
    const cx = w * v + w / 2;
    const cy = canvas.height / 2;
    for (const [sx, sy, d] of pts) {
      const shade = Math.round(90 + 120 * ((d + 1.8) / 3.6));
      ctx.fillStyle = `rgb(${shade}, ${Math.round(shade * 0.8)}, ${Math.round(shade * 0.55)})`;
      ctx.fillRect(cx + sx * scale - px / 2, cy - sy * scale - px / 2, px, px);
    }
    ctx.fillStyle = '#777';
    ctx.fillText(`${Math.round((360 * v) / VIEWS)}°`, cx - 8, canvas.height - 6);
  }
  return cells.length;
}

/** Draws the grid's cube, every hypothesis's camera (dot size = probability) and the best. */
function drawPose(pose) {
  const canvas = $('pose');
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  const view = viewer(Math.PI / 6, ELEVATION);
  const dist = Math.hypot(...pose.translation) || 1;
  const scale = canvas.width / 2 / (dist * 1.25);
  const [cx, cy] = [canvas.width / 2, canvas.height / 2];
  const to = (p) => {
    const [x, y] = view(p);
    return [cx + x * scale, cy - y * scale];
  };
  // The shape's cube [-1, 1]^3.
  ctx.strokeStyle = '#999';
  for (const [a, b] of [[0, 1], [1, 3], [3, 2], [2, 0], [4, 5], [5, 7], [7, 6], [6, 4], [0, 4], [1, 5], [2, 6], [3, 7]]) {
    const corner = (i) => [i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1];
    ctx.beginPath();
    ctx.moveTo(...to(corner(a)));
    ctx.lineTo(...to(corner(b)));
    ctx.stroke();
  }
  // The ground circle the cameras sit around.
  ctx.strokeStyle = '#ddd';
  ctx.beginPath();
  for (let i = 0; i <= 64; i++) {
    const a = (2 * Math.PI * i) / 64;
    const [x, y] = to([dist * Math.sin(a), 0, dist * Math.cos(a)]);
    i ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
  }
  ctx.stroke();
  const pmax = Math.max(...pose.hypotheses.map((h) => h.probability));
  pose.hypotheses.forEach((h, i) => {
    const [x, y] = to(cameraCentre(h.azimuth, h.elevation, pose.translation));
    ctx.fillStyle = i === pose.best ? '#d33' : '#3b7dd8';
    ctx.beginPath();
    ctx.arc(x, y, 2 + 6 * (h.probability / pmax), 0, 2 * Math.PI);
    ctx.fill();
  });
  // The best camera: a line of sight to the origin.
  const c = cameraCentre(pose.azimuth, pose.elevation, pose.translation);
  ctx.strokeStyle = '#d33';
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(...to(c));
  ctx.lineTo(...to([0, 0, 0]));
  ctx.stroke();
  ctx.lineWidth = 1;
}

function drawHypotheses(pose) {
  const deg = (r) => ((r * 180) / Math.PI).toFixed(1);
  const rows = pose.hypotheses.map(
    (h, i) =>
      `<tr class="${i === pose.best ? 'best' : ''}"><td>${i}</td><td>${deg(h.azimuth)}°</td><td>${deg(h.elevation)}°</td>` +
      `<td>${h.probability.toFixed(4)}</td><td style="text-align:left"><span class="bar" style="width:${Math.round(h.probability * 300)}px"></span></td></tr>`,
  );
  $('hypotheses').innerHTML = '<tr><th>#</th><th>azimuth</th><th>elevation</th><th>p</th><th></th></tr>' + rows.join('');
}

/** FNV-1a of the occupancy bytes, printed so that a test can compare grids. */
function fnv1a(bytes) {
  let h = 0x811c9dc5;
  for (const b of bytes) h = Math.imul(h ^ b, 0x01000193) >>> 0;
  return h.toString(16).padStart(8, '0');
}

let mvc = null;
let last = null;

async function run(name, blob) {
  status(`running ${name}…`);
  const { rgba, width, height, bitmap } = await rgbaOf(blob);
  const input = $('input').getContext('2d');
  input.imageSmoothingEnabled = false;
  input.drawImage(bitmap, 0, 0, 128, 128);
  const shape = mvc.predictShape(rgba, width, height);
  const pose = mvc.predictPose(rgba, width, height);
  last = { name, shape, pose };
  render();
  $('times').textContent =
    `shape network ${shape.ms.toFixed(1)} ms, pose network ${pose.ms.toFixed(1)} ms ` +
    `(${mvc.imageSize}x${mvc.imageSize} input, ${mvc.gridSize}^3 voxels, int8, this browser, after three warm-up calls)`;
  $('numbers').textContent = JSON.stringify(
    {
      image: name,
      occupancy_fnv1a: fnv1a(shape.occupancy),
      occupied: shape.occupancy.reduce((n, v) => n + (v >= 128), 0),
      best: pose.best,
      hypotheses: pose.hypotheses,
      translation: pose.translation,
      shape_ms: shape.ms,
      pose_ms: pose.ms,
    },
    null,
    1,
  );
  status(`done: ${name}`);
  document.body.dataset.done = name;
}

function render() {
  if (!last) return;
  const threshold = Number($('threshold').value) || 0.5;
  const n = drawVoxels(last.shape.occupancy, last.shape.gridSize, threshold);
  $('voxcaption').textContent = `predicted voxels (occupancy >= ${threshold}, ${n} surface voxels), turntable of ${VIEWS} views at ${Math.round((ELEVATION * 180) / Math.PI)}° elevation`;
  drawPose(last.pose);
  drawHypotheses(last.pose);
}

async function main() {
  for (const src of BUNDLED) $('bundled').add(new Option(src.split('/').pop(), src));
  try {
    mvc = await load({ wasm: WASM, model: MODEL });
  } catch (e) {
    status(`cannot load the model: ${e.message}`, true);
    document.body.dataset.error = e.message;
    return;
  }
  // Three warm-up calls of each network on a blank image, so that the times shown are those
  // of the engine's optimising tier rather than its first compilation.
  const blank = new Uint8Array(mvc.imageSize * mvc.imageSize * 4);
  for (let i = 0; i < 3; i++) {
    mvc.predictShape(blank, mvc.imageSize, mvc.imageSize);
    mvc.predictPose(blank, mvc.imageSize, mvc.imageSize);
  }
  const runSafely = (name, get) =>
    get()
      .then((blob) => run(name, blob))
      .catch((e) => {
        status(`${name}: ${e.message}`, true);
        document.body.dataset.error = e.message;
      });
  const bundled = () => runSafely($('bundled').value, () => fetch($('bundled').value).then((r) => r.blob()));
  $('bundled').addEventListener('change', bundled);
  $('file').addEventListener('change', () => {
    const f = $('file').files[0];
    if (f) runSafely(f.name, async () => f);
  });
  $('threshold').addEventListener('change', render);
  const pick = params.get('image');
  if (pick) $('bundled').value = pick;
  if (params.get('threshold')) $('threshold').value = params.get('threshold');
  await bundled();
}

main();

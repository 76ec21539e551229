// Types of the mvc-wasm ES module (index.js).

/** Bytes, a fetch Response, a URL, or (in Node) a file path. */
export type Source = Uint8Array | ArrayBuffer | ArrayBufferView | Response | URL | string;

/** A camera pose: azimuth and elevation in radians, translation in grid units. */
export interface PoseInput {
  azimuth: number;
  elevation: number;
  translation: readonly [number, number, number] | number[];
}

/** The shape network's output. */
export interface ShapeResult {
  /** `gridSize^3` bytes, `[z][y][x]`, 255 = occupied. */
  occupancy: Uint8Array;
  gridSize: number;
  /** Time of the network call, milliseconds. */
  ms: number;
}

/** One pose hypothesis. */
export interface Hypothesis {
  azimuth: number;
  elevation: number;
  probability: number;
}

/** The pose network's output. */
export interface PoseResult {
  hypotheses: Hypothesis[];
  /** Index of the most probable hypothesis. */
  best: number;
  /** The most probable hypothesis's angles (radians). */
  azimuth: number;
  elevation: number;
  translation: [number, number, number];
  ms: number;
}

/** The fixed-point consistency loss. */
export interface ScoreResult {
  /** Q16: 65536 = 1. */
  lossQ16: number;
  /** `lossQ16 / 65536`. */
  loss: number;
  ms: number;
}

/** The result of pose refinement. */
export interface RefineResult {
  /** Quaternion `[w, x, y, z]`. */
  rotation: number[];
  translation: number[];
  azimuth: number;
  elevation: number;
  initialLoss: number;
  loss: number;
  /** Steps that lowered the loss. */
  accepted: number;
  ms: number;
}

/** Refinement options. */
export interface RefineOptions {
  /** Gradient steps (default 10). */
  steps?: number;
}

/** A loaded model over one instance of the module. */
export class Mvc {
  private constructor(exports: WebAssembly.Exports);
  /** The network's input side (pixels). */
  readonly imageSize: number;
  /** The occupancy grid's side (voxels). */
  readonly gridSize: number;
  /** Pose hypotheses. */
  readonly hypotheses: number;
  /** Bytes of the model's arena. */
  readonly arenaBytes: number;
  /** The shape network on an RGBA image (resampled to `imageSize` when needed). */
  predictShape(rgba: Uint8Array | Uint8ClampedArray, width: number, height: number): ShapeResult;
  /** The pose network on an RGBA image. */
  predictPose(rgba: Uint8Array | Uint8ClampedArray, width: number, height: number): PoseResult;
  /** The consistency loss of `occupancy` seen from `pose` against a depth image (u16 thousandths). */
  score(occupancy: Uint8Array, depth: Uint16Array, pose: PoseInput): ScoreResult;
  /** Gradient steps on `pose` against a depth image. */
  refine(occupancy: Uint8Array, depth: Uint16Array, pose: PoseInput, options?: RefineOptions): RefineResult;
}

/** Instantiates the module and loads an int8 model blob. Throws an Error with the module's message. */
export function load(options: { wasm: Source; model: Source }): Promise<Mvc>;

/** The network input (`size x size` RGB bytes) from an RGBA image; alpha is ignored. */
export function toRgb(
  rgba: Uint8Array | Uint8ClampedArray,
  width: number,
  height: number,
  size: number,
): Uint8Array;

/** Whether this engine runs WebAssembly SIMD (the module needs it). */
export function simdSupported(): boolean;

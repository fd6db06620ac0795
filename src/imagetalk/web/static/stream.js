// What the server sends for the motion: the ITWS vertex stream (imagetalk/web/codec.py), an utterance's
// stream growing part by part, and the NDJSON lines of /speak.
//
// A stream is { fps, frames, n, data, tongue, gaze, head, duration }: `data` holds `frames` frames of `n` numbers
// (x, y per vertex, the offset from the neutral mask in image pixels), frame after frame; `tongue` one number
// a frame, how far the tongue's tip is forward (0 to 1; zeros from a version 1 stream); `gaze` two a frame,
// where the eyes turn (x towards the image's right, y up, degrees; zeros before version 3); `head` two a
// frame, the head's yaw and pitch (degrees; zeros before version 4), which turn the face's depth for the
// depth test (gl.js).

export function fromBase64(text) {
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return bytes;
}

// The ITWS stream: header, then deflated per-vertex frame differences (version 2: then the tongue's;
// version 3: then the gaze's x and y; version 4: then the head's yaw and pitch).
const TONGUE_STEP = 1 / 64; // codec.TONGUE_STEP
const GAZE_STEP = 0.25; // codec.GAZE_STEP
const HEAD_STEP = 1 / 16; // codec.HEAD_STEP

// Two channels a frame from `at` on (the gaze's, the head's), summed and scaled, interleaved per frame.
function pairs(values, at, frames, step, out) {
  for (let axis = 0; axis < 2; axis++) {
    let sum = 0;
    const from = (at + axis) * frames;
    for (let f = 0; f < frames; f++) { sum += values[from + f]; out[2 * f + axis] = sum * step; }
  }
}

export async function decodeStream(b64) {
  const bytes = fromBase64(b64);
  const view = new DataView(bytes.buffer);
  const magic = String.fromCharCode(...bytes.slice(0, 4));
  if (magic !== "ITWS") throw new Error("not a vertex stream");
  const version = view.getUint8(4), width = view.getUint8(5), vertices = view.getUint16(6, true);
  const frames = view.getUint32(8, true);
  const fps = view.getFloat32(12, true), step = view.getFloat32(16, true);
  const inflated = await new Response(new Blob([bytes.slice(20)]).stream()
    .pipeThrough(new DecompressionStream("deflate"))).arrayBuffer();
  const values = width === 1 ? new Int8Array(inflated) : new Int16Array(inflated);
  const n = vertices * 2;
  const data = new Float32Array(frames * n);
  for (let k = 0; k < n; k++) {
    let sum = 0;
    for (let f = 0; f < frames; f++) { sum += values[k * frames + f]; data[f * n + k] = sum * step; }
  }
  const tongue = new Float32Array(frames);
  if (version >= 2) {
    let sum = 0;
    for (let f = 0; f < frames; f++) { sum += values[n * frames + f]; tongue[f] = sum * TONGUE_STEP; }
  }
  const gaze = new Float32Array(2 * frames), head = new Float32Array(2 * frames);
  if (version >= 3) pairs(values, n + 1, frames, GAZE_STEP, gaze);
  if (version >= 4) pairs(values, n + 3, frames, HEAD_STEP, head);
  return { fps, frames, n, data, tongue, gaze, head, duration: frames / fps };
}

// The pose at time `t` (seconds): linear interpolation between the two nearest frames, into `out`.
export function sample(stream, t, out) {
  const f = Math.max(0, Math.min(stream.frames - 1, t * stream.fps));
  const i0 = Math.floor(f), i1 = Math.min(i0 + 1, stream.frames - 1), w = f - i0, n = stream.n;
  const d = stream.data;
  for (let k = 0; k < n; k++) out[k] = d[i0 * n + k] * (1 - w) + d[i1 * n + k] * w;
  return out;
}

// The tongue at time `t`, interpolated as `sample` interpolates the pose.
export function sampleTongue(stream, t) {
  if (!stream.tongue || !stream.frames) return 0;
  const f = Math.max(0, Math.min(stream.frames - 1, t * stream.fps));
  const i0 = Math.floor(f), i1 = Math.min(i0 + 1, stream.frames - 1), w = f - i0;
  return stream.tongue[i0] * (1 - w) + stream.tongue[i1] * w;
}

// A two-a-frame track at time `t`, interpolated as `sample` interpolates the pose.
function samplePair(stream, g, t) {
  if (!g || !stream.frames) return [0, 0];
  const f = Math.max(0, Math.min(stream.frames - 1, t * stream.fps));
  const i0 = Math.floor(f), i1 = Math.min(i0 + 1, stream.frames - 1), w = f - i0;
  return [g[2 * i0] * (1 - w) + g[2 * i1] * w, g[2 * i0 + 1] * (1 - w) + g[2 * i1 + 1] * w];
}

// The gaze at time `t`, [x, y] degrees.
export const sampleGaze = (stream, t) => samplePair(stream, stream.gaze, t);

// The head's turn at time `t`, [yaw, pitch] degrees.
export const sampleHead = (stream, t) => samplePair(stream, stream.head, t);

export const emptyStream = () => ({ fps: 30, frames: 0, n: 0, data: new Float32Array(0), tongue: new Float32Array(0),
  gaze: new Float32Array(0), head: new Float32Array(0), duration: 0 });

// A part's frames overwrite the stream from its first frame on (the server re-sends the few frames the
// new speech changed, long before they are shown).
export function placeFrames(stream, chunk, from) {
  const s = stream, n = chunk.n, need = (from + chunk.frames) * n;
  if (s.data.length < need) {
    const grown = new Float32Array(Math.max(need, 2 * s.data.length));
    grown.set(s.data.subarray(0, Math.min(s.frames * s.n, grown.length)));
    s.data = grown;
  }
  if (s.tongue.length < from + chunk.frames) {
    const grown = new Float32Array(Math.max(from + chunk.frames, 2 * s.tongue.length));
    grown.set(s.tongue.subarray(0, Math.min(s.frames, grown.length)));
    s.tongue = grown;
  }
  for (const key of ["gaze", "head"]) {
    if (s[key].length < 2 * (from + chunk.frames)) {
      const grown = new Float32Array(Math.max(2 * (from + chunk.frames), 2 * s[key].length));
      grown.set(s[key].subarray(0, Math.min(2 * s.frames, grown.length)));
      s[key] = grown;
    }
  }
  s.data.set(chunk.data, from * n);
  s.tongue.set(chunk.tongue, from);
  s.gaze.set(chunk.gaze, 2 * from);
  s.head.set(chunk.head, 2 * from);
  s.n = n; s.fps = chunk.fps; s.frames = from + chunk.frames;
}

// Newline-delimited JSON, each message handed over (and awaited) as soon as its line is complete.
export async function readLines(response, handle) {
  const reader = response.body.getReader(), decoder = new TextDecoder();
  let text = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (value) text += decoder.decode(value, { stream: true });
    for (let nl = text.indexOf("\n"); nl >= 0; nl = text.indexOf("\n")) {
      const line = text.slice(0, nl);
      text = text.slice(nl + 1);
      if (line.trim()) await handle(JSON.parse(line));
    }
    if (done) return;
  }
}

// A reusable Float32Array of length n.
export class Scratch {
  constructor() { this.v = null; }
  get(n) { if (!this.v || this.v.length !== n) this.v = new Float32Array(n); return this.v; }
}

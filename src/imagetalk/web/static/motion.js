// The face's motion at each frame: the looped idle stream, or the speech stream at the sound's time, with
// the jump between the two faded out.

import { sample, sampleGaze, sampleHead, sampleTongue, Scratch } from "./stream.js";

const FADE_S = 0.15; // the jump between streams (idle <-> speech) fades out over this
const LOOP_FADE_S = 1.0; // cross-fade at the seam of the looped idle stream

export class Motion {
  constructor() {
    this.idle = null; this.idleStart = 0; // the idle stream, looped from performance time idleStart
    this.shown = null; // the offsets last drawn (null: none, or a key frame)
    this.tongue = 0; // how far the tongue's tip is forward in the offsets last given (0 to 1)
    this.gaze = [0, 0]; // where the eyes turn in the offsets last given ([x, y] degrees, x right, y up)
    // The head's turn in the offsets last given ([yaw, pitch] degrees): it turns the face's depth for the depth
    // test only, so it is not faded across a switch of stream (the offsets are).
    this.head = [0, 0];
    this.from = null; this.fromTime = 0; this.jump = null; // the fade of a switch of stream
    this.scratchA = new Scratch(); this.scratchB = new Scratch();
  }

  setIdle(stream, now) {
    this.startFade(now);
    this.idle = stream; this.idleStart = now;
  }

  clearIdle() { this.idle = null; }

  // The idle stream loops; its seam is hidden by cross-fading its tail into its head.
  idleOffsets(now) {
    const s = this.idle, n = s.n, out = this.scratchA.get(n);
    const period = s.duration - LOOP_FADE_S;
    const t = ((now - this.idleStart) / 1000) % period;
    sample(s, t, out);
    this.gaze = sampleGaze(s, t); this.head = sampleHead(s, t);
    if (t < LOOP_FADE_S) {
      const tail = sample(s, t + period, this.scratchB.get(n)), w = t / LOOP_FADE_S;
      for (let k = 0; k < n; k++) out[k] = tail[k] * (1 - w) + out[k] * w;
      const g = sampleGaze(s, t + period);
      this.gaze = [g[0] * (1 - w) + this.gaze[0] * w, g[1] * (1 - w) + this.gaze[1] * w];
      const h = sampleHead(s, t + period);
      this.head = [h[0] * (1 - w) + this.head[0] * w, h[1] * (1 - w) + this.head[1] * w];
    }
    return out;
  }

  // The offsets to draw at `now`. `speech`: { stream, time } while an utterance is heard, else null.
  offsets(now, speech) {
    let offsets = null;
    this.tongue = speech ? sampleTongue(speech.stream, speech.time) : 0; // the idle face's tongue lies low
    if (speech) {
      offsets = sample(speech.stream, speech.time, this.scratchA.get(speech.stream.n));
      this.gaze = sampleGaze(speech.stream, speech.time); this.head = sampleHead(speech.stream, speech.time);
    } else if (this.idle) offsets = this.idleOffsets(now);
    else { this.gaze = [0, 0]; this.head = [0, 0]; }
    if (!offsets) return null;
    // A switch of stream fades out the jump it makes, not the new stream: the difference between the pose
    // last shown and the new stream's first pose decays to nothing, while the new stream moves in full from
    // its first frame (a cross-fade would damp the mouth's first shaping, which starts with the sound).
    if (this.from) {
      const w = (now - this.fromTime) / 1000 / FADE_S;
      if (w >= 1 || this.from.length !== offsets.length) this.from = null;
      else {
        if (!this.jump) this.jump = this.from.map((value, k) => value - offsets[k]);
        for (let k = 0; k < offsets.length; k++) offsets[k] += this.jump[k] * (1 - w);
      }
    }
    return offsets;
  }

  // `start`: the new stream's pose at its own time 0, when known. The jump is measured against it, so that
  // the motion the new stream makes between its time 0 and the first frame drawn is kept.
  startFade(now, start = null) {
    if (!this.shown) return;
    this.from = Float32Array.from(this.shown); this.fromTime = now;
    this.jump = start && start.length === this.from.length ? this.from.map((value, k) => value - start[k]) : null;
  }

  // What was drawn: `offsets`, or null for a key frame (nothing to fade from).
  drawn(offsets) { this.shown = offsets ? Float32Array.from(offsets) : null; }
}

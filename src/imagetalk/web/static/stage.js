// The stage: the face's canvases, and the frame loop that puts the motion on the mask and draws it.

import { createRenderer } from "./gl.js";
import { Scratch } from "./stream.js";
import { $ } from "./ui.js";

const MAX_CSS = 640; // the longest side of the stage on screen
const SOFTWARE_IDLE_MS = 66; // the idle face's frame interval when drawn without a GPU

export const stageScale = (width, height) => Math.min(1, MAX_CSS / Math.max(width, height));

export class Stage {
  // `motion`: the Motion; `speaker`: the Speaker (the sound's clock, the utterance); `editor`: the Editor
  // (the mask drawn on, a key frame, the overlay); `mouth`: the Mouth (its interior).
  constructor({ motion, speaker, editor, mouth }) {
    Object.assign(this, { motion, speaker, editor, mouth });
    this.face = null; this.renderer = null;
    this.frames = 0; this.drawnAt = 0; // frames drawn, and when the last was
    this.gaze = [0, 0]; // where the eyes of the last frame drawn turn ([x, y] degrees)
    this.pos = new Scratch(); this.uv = new Scratch();
    this.frame = this.frame.bind(this);
  }

  // A new face (or a new framing of it): new canvases at the size of its crop on screen, and its renderer
  // (returned). `face.crop` is [x0, y0, x1, y1] in image pixels.
  show(face, image, triangles) {
    this.face = face;
    const [x0, y0, x1, y1] = face.crop;
    const w = Math.round((x1 - x0) * face.scale), h = Math.round((y1 - y0) * face.scale);
    // A new canvas each time: a canvas keeps the first kind of context it was given.
    const old = $("gl"), gl = document.createElement("canvas");
    gl.id = "gl"; gl.width = w; gl.height = h; old.replaceWith(gl);
    const overlay = $("overlay"); overlay.width = w; overlay.height = h;
    this.renderer = createRenderer(gl, image, triangles, face.width, face.height, face.crop);
    this.renderer.prepare(this.editor.mouth);
    this.renderer.prepareEyes(this.editor.eyes);
    return this.renderer;
  }

  // The positions last drawn (null before the first frame).
  lastDrawn() { return this.pos.v; }

  start() { requestAnimationFrame(this.frame); }

  frame(now) {
    requestAnimationFrame(this.frame);
    this.speaker.follow(now);
    if (!this.renderer || !this.editor.neutral) return;
    // From Speak until the first sound no new frame is drawn: the idle motion is slow, so a tenth of a second
    // of stillness does not show, and drawing (in software, without a GPU) takes much of a core that, with
    // the server on the same machine, the voice needs, and holds up the next frame, the utterance's first
    // (benchmarks/bench_web.py).
    if (this.speaker.waiting() && this.frames > 0) return;
    // Drawn without a GPU, each frame costs most of a core (measured in headless Chromium: 1.9 cores at 30 fps),
    // which the voice on the same machine needs when Speak is pressed; the idle face moves slowly, so it is
    // drawn at 15 fps. Speech, editing and key frames are drawn at every frame the browser offers.
    const idle = !this.speaker.speaking && this.editor.still();
    if (this.renderer.software && idle && this.frames > 0 && now - this.drawnAt < SOFTWARE_IDLE_MS) return;
    this.drawnAt = now;
    const base = this.editor.base(), expr = this.editor.expr, { width, height } = this.face;
    const n = base.length, pos = this.pos.get(n), uv = this.uv.get(n);
    for (let i = 0; i < n; i += 2) { uv[i] = (base[i] + 0.5) / width; uv[i + 1] = (base[i + 1] + 0.5) / height; }
    if (expr) {
      pos.set(expr);
      this.motion.drawn(null);
    } else {
      const offsets = this.motion.offsets(now, this.speaker.pose());
      for (let i = 0; i < n; i++) pos[i] = base[i] + (offsets ? offsets[i] : 0);
      this.motion.drawn(offsets);
    }
    // A key frame being edited looks where its gaze sliders say.
    this.gaze = expr ? this.editor.exprGaze() : this.motion.gaze;
    const eyes = this.editor.eyes ? { pos, base, params: this.editor.eyes, gaze: this.gaze } : null;
    // The face's depth turned by the head's turn of the stream (a key frame looks straight ahead).
    const depth = this.editor.head ? { params: this.editor.head, turn: expr ? [0, 0] : this.motion.head } : null;
    this.renderer.draw(pos, uv, this.mouth.state(pos, base, this.editor.mouth, expr ? 0 : this.motion.tongue), eyes,
      depth);
    this.frames++;
    this.editor.drawOverlay(pos, base);
    this.speaker.noteMouth(now, pos);
  }
}

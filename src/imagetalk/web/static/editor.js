// The editors on the stage's overlay canvas: the mask (paper §5.2, Figure 7: move or resize its box, drag a
// vertex with or without force, undo, reset, save and load) and the expression key frames (paper §2.1).
//
// The server does the editing (face.edit); while a drag goes on, its answers are shown as a preview, and the
// drag's end commits it. The stage asks `base()` for the mask to draw on, `expr` for a key frame being edited.

import * as api from "./api.js";
import { Articulation } from "./articulation.js";
import { KeyGaze } from "./keygaze.js";
import { $, clearError, download, say } from "./ui.js";

export class Editor {
  // `info`: the server's /api/info (triangles, movable); `onChange()`: the mask or the pool changed.
  constructor({ info, onChange, speaking = () => false }) {
    this.info = info; this.onChange = onChange; this.speaking = speaking;
    this.sid = null; this.scale = 1; this.origin = [0, 0]; // the face; its image pixels to CSS pixels from `origin`
    this.frames = null; this.frame = "full"; // each framing's crop, and the default one (from the server)
    this.neutral = null; this.box = null; this.angle = 0; this.undo = 0; // the mask as the server has it
    this.mouth = null; // the mouth interior's numbers, sent with the mask
    this.eyes = null; // each eye's numbers and images (right, left), sent with the mask
    this.head = null; // the face's depth for the depth test (FaceView.depth_parameters), sent with the mask
    this.irises = [null, null]; // each eye's iris, [x, y, r] in image pixels or null (right, left)
    this.preview = null; this.previewBox = null; this.dragging = null; // a drag under way
    this.expr = null; this.exprName = ""; // the key frame being edited
    this.exprAsked = 0; // counts key-frame requests, so a late answer is dropped
    this.exprShown = null; // the key frame as the server last posed it (the user's drags are expr minus it)
    this.articulation = new Articulation($("articulation"), info.articulation, (pose) => this.articulated(pose),
      () => this.keyGaze.value());
    // The key frame's gaze: its pose comes with the mouth the sliders set, if they were moved.
    this.keyGaze = new KeyGaze($("key-gaze"), info.gaze, {
      request: (gaze) => (this.articulation.touched ? api.articulate(this.sid, this.exprName, this.articulation.params(), gaze)
        : api.look(this.sid, this.exprName, gaze)),
      onPose: (pose) => this.articulated(pose),
    });
    this.inFlight = false; this.pending = null; // one edit request at a time; the latest waiting
  }

  setFace(face, mask, expressions) {
    this.sid = face.sid;
    this.setView(face);
    this.expr = null; this.preview = null;
    $("edit-expr").checked = false;
    this.apply(mask);
    this.fillExpressions(expressions);
  }

  // The face's framing changed: its scale on screen and the crop's corner.
  setView(face) { this.scale = face.scale; this.origin = face.crop.slice(0, 2); }

  apply(mask) {
    this.neutral = Float32Array.from(mask.vertices.flat());
    if (mask.mouth) this.mouth = mask.mouth; // the interior's numbers (pipeline.mouth_parameters)
    if (mask.eyes) this.eyes = mask.eyes; // the eyes' (pipeline.eye_parameters)
    if (mask.head) this.head = mask.head; // the depth's (FaceView.depth_parameters)
    if (mask.irises) this.irises = mask.irises;
    if (mask.frames) { this.frames = mask.frames; this.frame = mask.frame; }
    this.box = mask.box; this.angle = mask.angle; this.undo = mask.undo; this.preview = null;
    this.updateButtons();
  }

  updateButtons() { $("undo").disabled = !this.sid || !this.undo; }

  // The mask the face is drawn on: the drag's preview while there is one.
  base() { return this.preview || this.neutral; }

  // Nothing is being edited (the idle face may be drawn less often).
  still() { return !this.dragging && !this.preview && !this.expr; }

  attach(overlay) {
    overlay.addEventListener("pointerdown", (e) => this.pointerDown(e));
    overlay.addEventListener("pointermove", (e) => this.pointerMove(e));
    overlay.addEventListener("pointerup", (e) => this.pointerUp(e));
    overlay.addEventListener("pointercancel", () => { this.dragging = null; this.preview = null; });
  }

  // ------------------------------------------------------------------ dragging

  imagePoint(event) {
    const rect = $("overlay").getBoundingClientRect();
    const [ox, oy] = this.origin;
    return [(event.clientX - rect.left) / this.scale + ox, (event.clientY - rect.top) / this.scale + oy];
  }

  // Image coordinates into the box's own (unrotated) frame.
  unroll([x, y]) {
    const c = Math.cos(this.angle), s = Math.sin(this.angle);
    return [c * x + s * y, -s * x + c * y];
  }

  nearestVertex(v, p, radius) {
    let best = -1, bestD = radius;
    const movable = this.info.movable;
    for (let i = 0; i < movable.length; i++) {
      if (!movable[i]) continue;
      const d = Math.hypot(v[2 * i] - p[0], v[2 * i + 1] - p[1]);
      if (d < bestD) { best = i; bestD = d; }
    }
    return best;
  }

  async sendEdit(request) {
    if (this.inFlight && !request.body.commit) { this.pending = request; return; }
    this.inFlight = true;
    try {
      const body = await api.editMask(this.sid, request.kind, request.body);
      if (request.body.commit) { this.apply(body); this.onChange(); } else if (this.dragging) {
        this.preview = Float32Array.from(body.vertices.flat());
        if (body.box) this.previewBox = body.box;
      }
    } catch (_) { this.preview = null; } finally {
      this.inFlight = false;
      if (this.pending) { const next = this.pending; this.pending = null; this.sendEdit(next); }
    }
  }

  // The iris whose middle is at `p` (image pixels), or -1.
  nearestIris(p) {
    return this.irises.findIndex((iris) => iris && Math.hypot(p[0] - iris[0], p[1] - iris[1]) < Math.max(0.7 * iris[2], 4 / this.scale));
  }

  pointerDown(event) {
    if (!this.sid) return;
    const p = this.imagePoint(event), radius = 8 / this.scale;
    // With the mask shown, an iris's circle is dragged by its middle (the lids' vertices lie on its rim).
    const eye = !this.expr && ($("show-mask").checked || $("edit-mask").checked) ? this.nearestIris(p) : -1;
    if (eye >= 0) {
      const [x, y] = this.irises[eye];
      this.dragging = { kind: "iris", eye, grab: [p[0] - x, p[1] - y], at: [x, y] };
    } else if (this.expr) {
      const index = this.nearestVertex(this.expr, p, radius);
      if (index >= 0) this.dragging = { kind: "expr", index };
    } else if ($("edit-mask").checked) {
      const index = this.nearestVertex(this.neutral, p, radius);
      const [x, y, w, h] = this.box, q = this.unroll(p);
      const corners = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]];
      const corner = corners.findIndex(([cx, cy]) => Math.hypot(cx - q[0], cy - q[1]) < 10 / this.scale);
      if (corner >= 0) this.dragging = { kind: "resize", corner, fixed: corners[(corner + 2) % 4] };
      else if (index >= 0) this.dragging = { kind: "vertex", index };
      else if (q[0] > x && q[0] < x + w && q[1] > y && q[1] < y + h) this.dragging = { kind: "move", start: q, box: [...this.box] };
    }
    if (this.dragging) { $("overlay").setPointerCapture(event.pointerId); event.preventDefault(); }
  }

  dragRequest(event, commit) {
    const d = this.dragging, p = this.imagePoint(event);
    if (d.kind === "iris") return { kind: "iris", body: { eye: d.eye, x: p[0] - d.grab[0], y: p[1] - d.grab[1], commit } };
    if (d.kind === "vertex") return { kind: "drag", body: { index: d.index, x: p[0], y: p[1], force: $("force").checked, commit } };
    const q = this.unroll(p);
    let box;
    if (d.kind === "move") box = [d.box[0] + q[0] - d.start[0], d.box[1] + q[1] - d.start[1], d.box[2], d.box[3]];
    else {
      const x0 = Math.min(q[0], d.fixed[0]), y0 = Math.min(q[1], d.fixed[1]);
      box = [x0, y0, Math.max(8, Math.abs(q[0] - d.fixed[0])), Math.max(8, Math.abs(q[1] - d.fixed[1]))];
    }
    return { kind: "box", body: { x: box[0], y: box[1], w: box[2], h: box[3], commit } };
  }

  pointerMove(event) {
    const d = this.dragging;
    if (!d) return;
    if (d.kind === "expr") {
      const p = this.imagePoint(event);
      this.expr[2 * d.index] = p[0]; this.expr[2 * d.index + 1] = p[1]; // move_vertex: this vertex only
      return;
    }
    if (d.kind === "iris") { // moved on the page; the server has it on release
      const p = this.imagePoint(event);
      d.at = [p[0] - d.grab[0], p[1] - d.grab[1]];
      return;
    }
    this.sendEdit(this.dragRequest(event, false));
  }

  pointerUp(event) {
    const d = this.dragging;
    if (!d) return;
    if (d.kind !== "expr") {
      this.pending = null;
      this.sendEdit(this.dragRequest(event, true)).finally(() => { this.preview = null; this.previewBox = null; });
    }
    this.dragging = null;
  }

  // ------------------------------------------------------------------ the overlay

  boxCorners() {
    const [x, y, w, h] = (this.dragging && this.previewBox) || this.box, c = Math.cos(this.angle), s = Math.sin(this.angle);
    return [[x, y], [x + w, y], [x + w, y + h], [x, y + h]].map(([u, v]) => [c * u - s * v, s * u + c * v]);
  }

  // The mesh, its movable vertices and (while the mask is edited) its box, over the face just drawn at `pos`.
  drawOverlay(pos, base) {
    const canvas = $("overlay"), ctx = canvas.getContext("2d"), s = this.scale, [ox, oy] = this.origin;
    const X = (x) => (x - ox) * s, Y = (y) => (y - oy) * s; // image pixels to the overlay's
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const editingMask = $("edit-mask").checked && !this.expr;
    // The mesh is a tool for editing: it is shown while the mask or a key frame is edited, never over a
    // face that speaks.
    if (!editingMask && !this.expr && (!$("show-mask").checked || this.speaking())) return;
    const v = this.expr ? pos : base, movable = this.info.movable;
    ctx.lineWidth = 1; ctx.strokeStyle = "rgba(120,255,160,0.55)"; ctx.beginPath();
    for (const [a, b, c] of this.info.triangles) {
      ctx.moveTo(X(v[2 * a]), Y(v[2 * a + 1])); ctx.lineTo(X(v[2 * b]), Y(v[2 * b + 1]));
      ctx.lineTo(X(v[2 * c]), Y(v[2 * c + 1])); ctx.closePath();
    }
    ctx.stroke();
    ctx.fillStyle = "rgba(255,230,80,0.9)";
    for (let i = 0; i < movable.length; i++) if (movable[i]) ctx.fillRect(X(v[2 * i]) - 1.5, Y(v[2 * i + 1]) - 1.5, 3, 3);
    if (this.dragging && this.dragging.kind === "vertex") {
      const i = this.dragging.index; ctx.fillStyle = "#f33";
      ctx.beginPath(); ctx.arc(X(v[2 * i]), Y(v[2 * i + 1]), 4, 0, 2 * Math.PI); ctx.fill();
    }
    if (!this.expr) {
      // Each iris as a circle (the dragged one where it is being dragged).
      ctx.lineWidth = 1.5; ctx.strokeStyle = "rgba(80,200,255,0.9)";
      this.irises.forEach((iris, eye) => {
        if (!iris) return;
        const d = this.dragging, [x, y] = d && d.kind === "iris" && d.eye === eye ? d.at : iris;
        ctx.beginPath(); ctx.arc(X(x), Y(y), iris[2] * s, 0, 2 * Math.PI); ctx.stroke();
        ctx.fillStyle = "rgba(80,200,255,0.9)"; ctx.fillRect(X(x) - 2, Y(y) - 2, 4, 4);
      });
    }
    if (editingMask && this.box) {
      const corners = this.boxCorners();
      ctx.strokeStyle = "#3af"; ctx.lineWidth = 2; ctx.beginPath();
      corners.forEach(([x, y], k) => (k ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
      ctx.closePath(); ctx.stroke(); ctx.fillStyle = "#3af";
      for (const [x, y] of corners) ctx.fillRect(X(x) - 5, Y(y) - 5, 10, 10);
    }
  }

  // ------------------------------------------------------------------ the mask's buttons (failures are shown by api.js)

  async undoEdit() { try { this.apply(await api.undoMask(this.sid)); this.onChange(); } catch (_) { /* shown */ } }

  async resetEdit() { try { this.apply(await api.resetMask(this.sid)); this.onChange(); } catch (_) { /* shown */ } }

  async saveMaskFile() { try { download(await api.maskFile(this.sid), "face.mask.json"); } catch (_) { /* shown */ } }

  async loadMaskFile(file) {
    if (!file || !this.sid) return;
    try {
      this.apply(await api.loadMaskFile(this.sid, file));
      clearError(); say(`mask loaded from ${file.name}`); this.onChange();
    } catch (_) { /* shown */ }
  }

  // ------------------------------------------------------------------ expressions (paper §2.1)

  fillExpressions(names) {
    const select = $("expr-name");
    select.replaceChildren();
    for (const [group, list] of Object.entries(names)) {
      const optgroup = document.createElement("optgroup"); optgroup.label = group;
      for (const name of list) { const o = document.createElement("option"); o.value = o.textContent = name; optgroup.append(o); }
      select.append(optgroup);
    }
    select.value = "open";
  }

  async showExpression() {
    const on = $("edit-expr").checked && this.sid;
    for (const id of ["save-expr", "forget-expr"]) $(id).disabled = !on;
    if (!on) { this.expr = null; this.articulation.edit(this.sid, null); this.keyGaze.edit(null); return; }
    // A quick change of key frame sends a second request before the first returns; only the
    // latest may land, or the editor would show one key frame under another's name.
    const asked = ++this.exprAsked;
    const body = await api.expression(this.sid, $("expr-name").value);
    if (asked !== this.exprAsked || !$("edit-expr").checked) return;
    this.expr = Float32Array.from(body.vertices.flat()); this.exprName = body.name;
    this.exprShown = Float32Array.from(this.expr);
    this.articulation.edit(this.sid, body.name); this.keyGaze.edit(body.name, body.gaze);
    say(`editing key frame “${body.name}”${body.edited ? " (your edit)" : ""}: drag vertices, then Save expression`);
  }

  // A new mouth from the sliders: the user's drags so far stay on top of it.
  articulated(pose) {
    if (!this.expr || pose.length !== this.expr.length) return;
    for (let i = 0; i < pose.length; i++) this.expr[i] = pose[i] + this.expr[i] - this.exprShown[i];
    this.exprShown = pose;
  }

  // The gaze sliders' look, for the eyes drawn on the key frame being edited.
  exprGaze() { return this.keyGaze.value(); }

  async saveExpression() {
    await this.keyGaze.settled(); // the lids shown are those of the gaze saved
    const vertices = [];
    for (let i = 0; i < this.expr.length; i += 2) vertices.push([this.expr[i], this.expr[i + 1]]);
    const body = await api.saveExpression(this.sid, this.exprName, vertices, this.keyGaze.value());
    this.expr = Float32Array.from(body.vertices.flat()); this.exprShown = Float32Array.from(this.expr);
    this.articulation.edit(this.sid, body.name); this.keyGaze.edit(body.name, body.gaze);
    this.showPool(body.pool); this.onChange();
    say(`saved “${body.name}” into your expression pool; speech now uses it`);
  }

  async forgetExpression() {
    try {
      this.showPool((await api.forgetExpression(this.sid, this.exprName)).pool);
      await this.showExpression(); this.onChange();
    } catch (_) { /* shown */ }
  }

  async downloadPool() { try { download(await api.poolFile(this.sid), "my_expressions.json"); } catch (_) { /* shown */ } }

  showPool(pool) {
    $("pool-list").textContent = pool.length ? `your pool: ${pool.join(", ")}` : "";
    $("download-pool").disabled = !pool.length;
  }
}

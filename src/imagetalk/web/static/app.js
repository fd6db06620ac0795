// Image Talk in the browser: draws the Talk Mask warp with WebGL (or a 2D canvas fallback),
// driven by the vertex stream the server sends, in time with the sound's own clock (Web Audio).
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const MAX_CSS = 640; // the longest side of the stage on screen
  const SOFTWARE_IDLE_MS = 66; // the idle face's frame interval when drawn without a GPU
  const FADE_S = 0.15; // the jump between streams (idle <-> speech) fades out over this
  const LOOP_FADE_S = 1.0; // cross-fade at the seam of the looped idle stream

  const state = {
    info: null, sid: null, width: 0, height: 0, scale: 1,
    neutral: null, preview: null, box: null, angle: 0, undo: 0,
    idle: null, idleStart: 0, speech: null, speaking: false, lastUtt: null, utt: null, timing: null,
    whole: false, prepare: true, // switches for comparisons (benchmarks/bench_web.py)
    preparedKey: null, prepared: null, // the body of the first part the server is making or has made
    from: null, fromTime: 0, jump: null, shown: null, frames: 0, drawnAt: 0,
    expr: null, exprName: "", dragging: null, renderer: null, image: null,
  };
  window.imagetalk = state; // for tests and the curious

  // ------------------------------------------------------------------ messages and requests

  function say(text) { $("status").textContent = text; }
  function fail(text) { const e = $("error"); e.textContent = text; e.hidden = false; }
  function clearError() { if (!$("error").hidden) { $("error").hidden = true; $("error").textContent = ""; } }

  async function api(path, options = {}) {
    let response;
    try {
      response = await fetch(path, options);
    } catch (error) {
      fail("the server cannot be reached; is 'imagetalk serve' still running?");
      throw error;
    }
    if (!response.ok) {
      let message = `request failed (${response.status})`;
      try { message = (await response.json()).error || message; } catch (_) { /* not JSON */ }
      fail(message);
      throw new Error(message);
    }
    return response;
  }
  const postJSON = (path, body, signal) => api(path, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body), signal });

  function download(blob, name) {
    const url = URL.createObjectURL(blob);
    const a = document.createElement("a");
    a.href = url; a.download = name; document.body.appendChild(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }

  function fromBase64(text) {
    const raw = atob(text);
    const bytes = new Uint8Array(raw.length);
    for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
    return bytes;
  }

  // The ITWS stream (see imagetalk/web/codec.py): header, then deflated per-vertex frame differences.
  async function decodeStream(b64) {
    const bytes = fromBase64(b64);
    const view = new DataView(bytes.buffer);
    const magic = String.fromCharCode(...bytes.slice(0, 4));
    if (magic !== "ITWS") throw new Error("not a vertex stream");
    const width = view.getUint8(5), vertices = view.getUint16(6, true), frames = view.getUint32(8, true);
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
    return { fps, frames, n, data, duration: frames / fps };
  }

  // Linear interpolation between the two nearest frames.
  function sample(stream, t, out) {
    const f = Math.max(0, Math.min(stream.frames - 1, t * stream.fps));
    const i0 = Math.floor(f), i1 = Math.min(i0 + 1, stream.frames - 1), w = f - i0, n = stream.n;
    const d = stream.data;
    for (let k = 0; k < n; k++) out[k] = d[i0 * n + k] * (1 - w) + d[i1 * n + k] * w;
    return out;
  }

  const scratchA = { v: null }, scratchB = { v: null };
  function buffer(holder, n) { if (!holder.v || holder.v.length !== n) holder.v = new Float32Array(n); return holder.v; }

  // The idle stream loops; its seam is hidden by cross-fading its tail into its head.
  function idleOffsets(now) {
    const s = state.idle, n = s.n, out = buffer(scratchA, n);
    const period = s.duration - LOOP_FADE_S;
    const t = ((now - state.idleStart) / 1000) % period;
    sample(s, t, out);
    if (t < LOOP_FADE_S) {
      const tail = sample(s, t + period, buffer(scratchB, n)), w = t / LOOP_FADE_S;
      for (let k = 0; k < n; k++) out[k] = tail[k] * (1 - w) + out[k] * w;
    }
    return out;
  }

  function currentOffsets(now) {
    let offsets = null;
    const u = state.utt;
    if (state.speaking && u && u.stream.frames) offsets = sample(u.stream, u.time, buffer(scratchA, u.stream.n));
    else if (state.idle) offsets = idleOffsets(now);
    if (!offsets) return null;
    // A switch of stream fades out the jump it makes, not the new stream: the difference between the pose
    // last shown and the new stream's first pose decays to nothing, while the new stream moves in full from
    // its first frame (a cross-fade would damp the mouth's first shaping, which starts with the sound).
    if (state.from) {
      const w = (now - state.fromTime) / 1000 / FADE_S;
      if (w >= 1 || state.from.length !== offsets.length) state.from = null;
      else {
        if (!state.jump) state.jump = state.from.map((value, k) => value - offsets[k]);
        for (let k = 0; k < offsets.length; k++) offsets[k] += state.jump[k] * (1 - w);
      }
    }
    return offsets;
  }

  // `start`: the new stream's pose at its own time 0, when known. The jump is measured against it, so that
  // the motion the new stream makes between its time 0 and the first frame drawn is kept.
  function startFade(now, start = null) {
    if (!state.shown) return;
    state.from = Float32Array.from(state.shown); state.fromTime = now;
    state.jump = start && start.length === state.from.length ? state.from.map((value, k) => value - start[k]) : null;
  }

  // ------------------------------------------------------------------ drawing

  const VERTEX_SHADER = `
    attribute vec2 aPos; attribute vec2 aUv; uniform vec2 uSize; varying vec2 vUv;
    void main() { vec2 c = (aPos + 0.5) / uSize * 2.0 - 1.0; gl_Position = vec4(c.x, -c.y, 0.0, 1.0); vUv = aUv; }`;
  const TEXTURE_SHADER = `
    precision mediump float; uniform sampler2D uTex; varying vec2 vUv;
    void main() { gl_FragColor = texture2D(uTex, vUv); }`;
  const COLOUR_SHADER = `
    precision mediump float; uniform vec4 uColour; varying vec2 vUv;
    void main() { gl_FragColor = uColour; }`;

  function compile(gl, vertexSource, fragmentSource) {
    const program = gl.createProgram();
    for (const [type, source] of [[gl.VERTEX_SHADER, vertexSource], [gl.FRAGMENT_SHADER, fragmentSource]]) {
      const shader = gl.createShader(type);
      gl.shaderSource(shader, source); gl.compileShader(shader);
      if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(shader));
      gl.attachShader(program, shader);
    }
    gl.bindAttribLocation(program, 0, "aPos"); gl.bindAttribLocation(program, 1, "aUv");
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
    return program;
  }

  function webglRenderer(canvas, image, triangles) {
    // Drawn without a GPU? A context the browser itself calls slow is refused at first; Chromium's SwiftShader
    // is not (headless Chromium draws with it), so the renderer's name is asked too.
    const options = { preserveDrawingBuffer: true, premultipliedAlpha: false, antialias: true };
    let gl = canvas.getContext("webgl", { ...options, failIfMajorPerformanceCaveat: true }), software = false;
    if (!gl) { gl = canvas.getContext("webgl", options); software = true; }
    if (!gl) return null;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    software = software || /swiftshader|llvmpipe|softpipe|software|basic render/i.test(name);
    const textured = compile(gl, VERTEX_SHADER, TEXTURE_SHADER);
    const coloured = compile(gl, VERTEX_SHADER, COLOUR_SHADER);
    const texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB, gl.RGB, gl.UNSIGNED_BYTE, image);
    for (const [key, value] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
      [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]]) gl.texParameteri(gl.TEXTURE_2D, key, value);
    const index = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, index);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint16Array(triangles.flat()), gl.STATIC_DRAW);
    const count = triangles.length * 3;
    const positions = gl.createBuffer(), uvs = gl.createBuffer(), mouth = gl.createBuffer();
    // The whole picture first, unwarped: the mesh covers only the head and its guard ring.
    const W = state.width - 0.5, H = state.height - 0.5;
    const quadPos = gl.createBuffer(), quadUv = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, quadPos);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-0.5, -0.5, W, -0.5, -0.5, H, W, H]), gl.STATIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, quadUv);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([0, 0, 1, 0, 0, 1, 1, 1]), gl.STATIC_DRAW);
    return {
      kind: "webgl", software,
      draw(pos, uv, mouthFan, alpha) {
        gl.viewport(0, 0, canvas.width, canvas.height);
        gl.clearColor(0, 0, 0, 1); gl.clear(gl.COLOR_BUFFER_BIT);
        gl.useProgram(textured);
        gl.uniform2f(gl.getUniformLocation(textured, "uSize"), state.width, state.height);
        gl.enableVertexAttribArray(0); gl.enableVertexAttribArray(1);
        gl.bindBuffer(gl.ARRAY_BUFFER, quadPos); gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, quadUv); gl.vertexAttribPointer(1, 2, gl.FLOAT, false, 0, 0);
        gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
        gl.bindBuffer(gl.ARRAY_BUFFER, positions); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.DYNAMIC_DRAW);
        gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, uvs); gl.bufferData(gl.ARRAY_BUFFER, uv, gl.DYNAMIC_DRAW);
        gl.enableVertexAttribArray(1); gl.vertexAttribPointer(1, 2, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, index);
        gl.drawElements(gl.TRIANGLES, count, gl.UNSIGNED_SHORT, 0);
        if (mouthFan && alpha > 0) {
          gl.useProgram(coloured);
          gl.uniform2f(gl.getUniformLocation(coloured, "uSize"), state.width, state.height);
          gl.uniform4f(gl.getUniformLocation(coloured, "uColour"), 0.16, 0.04, 0.05, alpha);
          gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
          gl.bindBuffer(gl.ARRAY_BUFFER, mouth); gl.bufferData(gl.ARRAY_BUFFER, mouthFan, gl.DYNAMIC_DRAW);
          gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
          gl.disableVertexAttribArray(1); gl.vertexAttrib2f(1, 0, 0);
          gl.drawArrays(gl.TRIANGLE_FAN, 0, mouthFan.length / 2);
          gl.disable(gl.BLEND);
        }
      },
    };
  }

  // Without WebGL: every triangle drawn as a clipped affine drawImage.
  function canvasRenderer(canvas, image, triangles) {
    const ctx = canvas.getContext("2d");
    return {
      kind: "2d", software: true,
      draw(pos, uv, mouthFan, alpha) {
        const s = canvas.width / state.width, W = state.width, H = state.height;
        ctx.setTransform(1, 0, 0, 1, 0, 0); ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
        for (const [a, b, c] of triangles) {
          const u0 = uv[2 * a] * W, v0 = uv[2 * a + 1] * H, u1 = uv[2 * b] * W, v1 = uv[2 * b + 1] * H;
          const u2 = uv[2 * c] * W, v2 = uv[2 * c + 1] * H;
          const x0 = pos[2 * a] * s, y0 = pos[2 * a + 1] * s, x1 = pos[2 * b] * s, y1 = pos[2 * b + 1] * s;
          const x2 = pos[2 * c] * s, y2 = pos[2 * c + 1] * s;
          const det = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0);
          if (Math.abs(det) < 1e-9) continue;
          const ma = ((x1 - x0) * (v2 - v0) - (x2 - x0) * (v1 - v0)) / det;
          const mb = ((y1 - y0) * (v2 - v0) - (y2 - y0) * (v1 - v0)) / det;
          const mc = ((x2 - x0) * (u1 - u0) - (x1 - x0) * (u2 - u0)) / det;
          const md = ((y2 - y0) * (u1 - u0) - (y1 - y0) * (u2 - u0)) / det;
          ctx.save(); ctx.beginPath();
          const cx = (x0 + x1 + x2) / 3, cy = (y0 + y1 + y2) / 3, grow = (x, c) => x + Math.sign(x - c) * 0.5;
          ctx.moveTo(grow(x0, cx), grow(y0, cy)); ctx.lineTo(grow(x1, cx), grow(y1, cy)); ctx.lineTo(grow(x2, cx), grow(y2, cy));
          ctx.closePath(); ctx.clip();
          ctx.setTransform(ma, mb, mc, md, x0 - ma * u0 - mc * v0, y0 - mb * u0 - md * v0);
          ctx.drawImage(image, 0, 0); ctx.restore();
        }
        if (mouthFan && alpha > 0) {
          ctx.fillStyle = `rgba(41,10,13,${alpha})`; ctx.beginPath();
          for (let i = 2; i < mouthFan.length; i += 2) ctx.lineTo(mouthFan[i] * s, mouthFan[i + 1] * s);
          ctx.closePath(); ctx.fill();
        }
      },
    };
  }

  let mouthInfo = null;
  function prepareMouth() {
    const g = state.info.groups, upper = g.inner_lip_upper, lower = g.inner_lip_lower;
    const inner = upper.concat(lower.slice(1, -1).reverse());
    const outer = g.outer_lip_upper.concat(g.outer_lip_lower.slice(1, -1).reverse());
    const mid = Math.floor(upper.length / 2);
    mouthInfo = { inner, outer, top: upper[mid], bottom: lower[mid] };
  }
  const gap = (v, m) => Math.hypot(v[2 * m.bottom] - v[2 * m.top], v[2 * m.bottom + 1] - v[2 * m.top + 1]);

  // The dark mouth interior, drawn when the inner lips part further than in the picture (as the video renderer does).
  function mouthFan(pos, base) {
    const m = mouthInfo;
    let low = Infinity, high = -Infinity;
    for (const i of m.outer) { low = Math.min(low, base[2 * i + 1]); high = Math.max(high, base[2 * i + 1]); }
    const opening = (gap(pos, m) - gap(base, m)) / (high - low || 1);
    if (opening <= 0.02) return [null, 0];
    const fan = new Float32Array(2 * (m.inner.length + 2));
    let cx = 0, cy = 0;
    m.inner.forEach((i, k) => { fan[2 * k + 2] = pos[2 * i]; fan[2 * k + 3] = pos[2 * i + 1]; cx += pos[2 * i]; cy += pos[2 * i + 1]; });
    fan[0] = cx / m.inner.length; fan[1] = cy / m.inner.length;
    fan[fan.length - 2] = fan[2]; fan[fan.length - 1] = fan[3];
    return [fan, Math.min(opening * 1.5, 1)];
  }

  function frame(now) {
    requestAnimationFrame(frame);
    followSound(now);
    if (!state.renderer || !state.neutral) return;
    // From Speak until the first sound no new frame is drawn: the idle motion is slow, so a tenth of a second
    // of stillness does not show, and drawing (in software, without a GPU) takes much of a core that, with
    // the server on the same machine, the voice needs, and holds up the next frame, the utterance's first
    // (benchmarks/bench_web.py).
    const waiting = state.utt && state.utt.active && !state.utt.playing;
    if (waiting && state.frames > 0) return;
    // Drawn without a GPU, each frame costs most of a core (measured in headless Chromium: 1.9 cores at 30 fps),
    // which the voice on the same machine needs when Speak is pressed; the idle face moves slowly, so it is
    // drawn at 15 fps. Speech, editing and key frames are drawn at every frame the browser offers.
    const idle = !state.speaking && !state.dragging && !state.preview && !state.expr;
    if (state.renderer.software && idle && state.frames > 0 && now - state.drawnAt < SOFTWARE_IDLE_MS) return;
    state.drawnAt = now;
    const base = state.preview || state.neutral;
    const n = base.length, pos = buffer(posHolder, n), uv = buffer(uvHolder, n);
    for (let i = 0; i < n; i += 2) { uv[i] = (base[i] + 0.5) / state.width; uv[i + 1] = (base[i + 1] + 0.5) / state.height; }
    if (state.expr) {
      pos.set(state.expr);
      state.shown = null;
    } else {
      const offsets = currentOffsets(now);
      for (let i = 0; i < n; i++) pos[i] = base[i] + (offsets ? offsets[i] : 0);
      state.shown = offsets ? Float32Array.from(offsets) : null;
    }
    const [fan, alpha] = mouthFan(pos, base);
    state.renderer.draw(pos, uv, fan, alpha);
    state.frames++;
    drawOverlay(pos, base);
    noteMouth(now, pos);
  }

  // For the latency figures: when the drawn lips first move away from where they were at Speak.
  const lipIndices = () => mouthInfo.inner.concat(mouthInfo.outer);
  const lipsOf = (pos) => (pos ? lipIndices().map((i) => [pos[2 * i], pos[2 * i + 1]]) : null);
  function noteMouth(now, pos) {
    const u = state.utt;
    if (!u || u.marks.mouth !== undefined) return;
    if (!u.lipsAtStart) { u.lipsAtStart = lipsOf(pos); return; }
    if (!u.playing) return;
    const lips = lipIndices();
    const moved = lips.some((i, k) => Math.hypot(pos[2 * i] - u.lipsAtStart[k][0], pos[2 * i + 1] - u.lipsAtStart[k][1]) > 0.5);
    if (moved) { u.marks.mouth = Math.round(now - u.started); setTimeout(() => showProgress(u), 250); }
  }
  const posHolder = { v: null }, uvHolder = { v: null };

  function boxCorners() {
    const [x, y, w, h] = (state.dragging && state.previewBox) || state.box, c = Math.cos(state.angle), s = Math.sin(state.angle);
    return [[x, y], [x + w, y], [x + w, y + h], [x, y + h]].map(([u, v]) => [c * u - s * v, s * u + c * v]);
  }

  function drawOverlay(pos, base) {
    const canvas = $("overlay"), ctx = canvas.getContext("2d"), s = state.scale;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const editingMask = $("edit-mask").checked && !state.expr;
    if (!$("show-mask").checked && !editingMask && !state.expr) return;
    const v = state.expr ? pos : base, movable = state.info.movable;
    ctx.lineWidth = 1; ctx.strokeStyle = "rgba(120,255,160,0.55)"; ctx.beginPath();
    for (const [a, b, c] of state.info.triangles) {
      ctx.moveTo(v[2 * a] * s, v[2 * a + 1] * s); ctx.lineTo(v[2 * b] * s, v[2 * b + 1] * s);
      ctx.lineTo(v[2 * c] * s, v[2 * c + 1] * s); ctx.closePath();
    }
    ctx.stroke();
    ctx.fillStyle = "rgba(255,230,80,0.9)";
    for (let i = 0; i < movable.length; i++) if (movable[i]) ctx.fillRect(v[2 * i] * s - 1.5, v[2 * i + 1] * s - 1.5, 3, 3);
    if (state.dragging && state.dragging.kind === "vertex") {
      const i = state.dragging.index; ctx.fillStyle = "#f33";
      ctx.beginPath(); ctx.arc(v[2 * i] * s, v[2 * i + 1] * s, 4, 0, 2 * Math.PI); ctx.fill();
    }
    if (editingMask && state.box) {
      const corners = boxCorners();
      ctx.strokeStyle = "#3af"; ctx.lineWidth = 2; ctx.beginPath();
      corners.forEach(([x, y], k) => (k ? ctx.lineTo(x * s, y * s) : ctx.moveTo(x * s, y * s)));
      ctx.closePath(); ctx.stroke(); ctx.fillStyle = "#3af";
      for (const [x, y] of corners) ctx.fillRect(x * s - 5, y * s - 5, 10, 10);
    }
  }

  // ------------------------------------------------------------------ streams

  function lifeSettings() {
    return {
      voice: $("voice").value, rate: +$("rate").value, emotion: $("emotion").value, strength: +$("strength").value,
      coarticulation: $("coarticulation").value, blink: $("blink").checked, head: +$("head").value,
      jitter: +$("jitter").value,
    };
  }

  async function loadIdle() {
    if (!state.sid) return;
    const body = await (await postJSON(`/api/s/${state.sid}/idle`, lifeSettings())).json();
    const stream = await decodeStream(body.stream);
    startFade(performance.now());
    state.idle = stream; state.idleStart = performance.now();
  }
  let idleTimer = 0;
  // The face or a setting changed: a new idle loop, and the text's first part made again.
  const afterChange = () => {
    clearTimeout(idleTimer); idleTimer = setTimeout(() => loadIdle().catch(() => {}), 150);
    state.preparedKey = null; schedulePrepare();
  };

  // Speak answers at once when the server already has the first part: it is made while the user types,
  // as soon as the typing pauses (and again after each utterance, for Speak pressed again). The server keeps
  // it for a request with exactly the same body, on the same face; anything else is made afresh.
  // A keystroke waits for the next one; a paste or an input method's commit (many characters at once) is
  // prepared at once. One request at a time: a change meanwhile is prepared when it is done.
  const PREPARE_AFTER_MS = 120;
  let prepareTimer = 0, preparing = false, prepareAgain = false;
  const speakBody = (text) => ({ ...lifeSettings(), text, whole: state.whole, fresh: !state.prepare });
  function schedulePrepare(delay = PREPARE_AFTER_MS) {
    clearTimeout(prepareTimer);
    if (state.prepare) prepareTimer = setTimeout(() => prepareNow().catch(() => {}), delay);
  }
  async function prepareNow() {
    if (preparing) { prepareAgain = true; return; }
    const text = $("text").value;
    if (!state.prepare || !state.sid || !text.trim() || text.length > state.info.max_text) return;
    if (state.utt && state.utt.active && !state.utt.done) { schedulePrepare(); return; } // the voice is busy
    const key = JSON.stringify(speakBody(text));
    if (key === state.preparedKey) return;
    state.preparedKey = key; state.prepared = null; preparing = true;
    try {
      const response = await fetch(`/api/s/${state.sid}/speak/prepare`, {
        method: "POST", headers: { "Content-Type": "application/json" }, body: key });
      if (state.preparedKey === key) { if (response.ok) state.prepared = key; else state.preparedKey = null; }
    } finally {
      preparing = false;
      if (prepareAgain) { prepareAgain = false; schedulePrepare(0); }
    }
  }

  // ------------------------------------------------------------------ sound: the parts back to back (Web Audio)

  // The server streams an utterance part by part (see docs/web.md): each part's WAV becomes an AudioBuffer
  // started on the one AudioContext timeline exactly where the previous part ends, so the parts play as one
  // sound. The pose is taken from that clock: the time heard now, mapped back to the utterance's time.
  const START_AHEAD_S = 0.012; // a part is started this far ahead, so its start time is exact
  // The smallest output buffer the browser allows: Chromium gives "interactive" 10 ms of buffer and 32 ms of
  // output latency, 0 gives 5 ms and 16 ms (measured headless), and the first sound comes that much sooner.
  // The graph is a few buffer sources into one gain, so so small a buffer costs the audio thread nothing.
  const LATENCY_HINT = 0;
  const sound = { ctx: null, out: null };

  // One context at the voice's sample rate: the buffers play unresampled and every part starts on a whole
  // sample. (The page's first context takes about 0.1 s to open, so it is opened before Speak is pressed.)
  function audioContext(rate) {
    const busy = state.utt && state.utt.active;
    if (sound.ctx && rate && sound.ctx.sampleRate !== rate && !busy) { sound.ctx.close().catch(() => {}); sound.ctx = null; }
    if (!sound.ctx) {
      const Context = window.AudioContext || window.webkitAudioContext;
      try { sound.ctx = new Context(rate ? { sampleRate: rate, latencyHint: LATENCY_HINT } : { latencyHint: LATENCY_HINT }); }
      catch (_) { sound.ctx = new Context({ latencyHint: LATENCY_HINT }); } // a rate this browser refuses
      sound.out = sound.ctx.createGain();
      sound.out.connect(sound.ctx.destination);
      state.sound = sound;
    }
    if (sound.ctx.state === "suspended") sound.ctx.resume().catch(() => {});
    return sound.ctx;
  }
  const voiceRate = () => (state.info.sample_rates || {})[$("voice").value];

  // The context time being heard at performance time `now` (the output's latency taken off).
  function heardTime(ctx, now) {
    const stamp = ctx.getOutputTimestamp ? ctx.getOutputTimestamp() : null;
    if (stamp && stamp.performanceTime > 0) {
      return stamp.contextTime + Math.max(-0.1, Math.min(0.1, (now - stamp.performanceTime) / 1000));
    }
    return ctx.currentTime - (ctx.outputLatency || ctx.baseLatency || 0);
  }

  // 16-bit mono PCM WAV (as imagetalk/web/codec.py writes it) to samples.
  function wavSamples(bytes) {
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const tag = (at) => String.fromCharCode(...bytes.subarray(at, at + 4));
    if (tag(0) !== "RIFF" || tag(8) !== "WAVE") throw new Error("the sound is not a WAV file");
    let at = 12, rate = 0, bits = 0, channels = 0;
    while (at + 8 <= bytes.length) {
      const size = view.getUint32(at + 4, true);
      if (tag(at) === "fmt ") {
        channels = view.getUint16(at + 10, true); rate = view.getUint32(at + 12, true); bits = view.getUint16(at + 22, true);
      } else if (tag(at) === "data") {
        if (bits !== 16 || channels !== 1) throw new Error("the sound is not 16-bit mono");
        const n = Math.floor(Math.min(size, bytes.length - at - 8) / 2), samples = new Float32Array(n);
        for (let i = 0; i < n; i++) samples[i] = view.getInt16(at + 8 + 2 * i, true) / 32767;
        return { rate, samples };
      }
      at += 8 + size + (size & 1);
    }
    throw new Error("the WAV file holds no sound");
  }

  function newUtterance(started, ctx) {
    return {
      started, ctx, active: true, playing: false, done: false, duration: null, time: 0, key: null,
      stream: { fps: 30, frames: 0, n: 0, data: new Float32Array(0), duration: 0 },
      segments: [], sources: [], parts: [], late: 0, marks: {}, controller: new AbortController(),
    };
  }

  function stopUtterance(u, now) {
    if (!u) return;
    if (u.active && state.speaking) { startFade(now); state.speaking = false; }
    u.active = false;
    u.controller.abort();
    for (const source of u.sources) { try { source.stop(); } catch (_) { /* not started */ } }
  }

  // A part's frames overwrite the stream from its first frame on (the server re-sends the few frames the
  // new speech changed, long before they are shown).
  function placeFrames(u, chunk, from) {
    const s = u.stream, n = chunk.n, need = (from + chunk.frames) * n;
    if (s.data.length < need) {
      const grown = new Float32Array(Math.max(need, 2 * s.data.length));
      grown.set(s.data.subarray(0, Math.min(s.frames * s.n, grown.length)));
      s.data = grown;
    }
    s.data.set(chunk.data, from * n);
    s.n = n; s.fps = chunk.fps; s.frames = from + chunk.frames;
  }

  function schedulePart(u, message, pcm) {
    const ctx = u.ctx, rate = pcm.rate;
    const buffer = ctx.createBuffer(1, Math.max(1, pcm.samples.length), rate);
    buffer.copyToChannel(pcm.samples, 0);
    const previous = u.segments[u.segments.length - 1];
    // A contiguous run: each part starts where the run's first part started plus the samples before it, on a
    // whole sample of the context (a start between two samples would play the part interpolated).
    const frameAt = (seconds) => Math.ceil(seconds * ctx.sampleRate - 1e-6);
    let runFrame = previous ? previous.runFrame : frameAt(ctx.currentTime + START_AHEAD_S);
    let runSample = previous ? previous.runSample : message.start_sample;
    let startFrame = runFrame + Math.round((message.start_sample - runSample) * ctx.sampleRate / rate);
    if (startFrame < frameAt(ctx.currentTime + 0.002)) { // too late to join on: a gap in the sound, the lips wait
      startFrame = runFrame = frameAt(ctx.currentTime + START_AHEAD_S); runSample = message.start_sample; u.late++;
    }
    const when = startFrame / ctx.sampleRate;
    const source = ctx.createBufferSource();
    source.buffer = buffer;
    source.connect(sound.out);
    source.start(when);
    const segment = { index: message.index, when, ahead: when - ctx.currentTime, offset: message.start_sample / rate,
      duration: pcm.samples.length / rate, samples: pcm.samples.length, runFrame, runSample, ended: null };
    source.onended = () => { segment.ended = ctx.currentTime; };
    u.segments.push(segment); u.sources.push(source);
  }

  // The utterance's time for the sound heard now: inside a part, its offset plus the time since it started;
  // in a gap (a late part), the end of the part before. Null before the first part is heard.
  function utteranceTime(u, heard) {
    for (let k = u.segments.length - 1; k >= 0; k--) {
      const seg = u.segments[k];
      if (seg.when <= heard) return seg.offset + Math.min(heard - seg.when, seg.duration);
    }
    return null;
  }

  function followSound(now) {
    const u = state.utt;
    if (!u || !u.active || !u.segments.length) return;
    const heard = heardTime(u.ctx, now), t = utteranceTime(u, heard);
    if (t === null) return;
    u.time = t;
    if (!u.playing) {
      u.playing = true; state.speaking = true; state.speech = u.stream;
      startFade(now, u.stream.frames ? sample(u.stream, 0, new Float32Array(u.stream.n)) : null);
      u.marks.motion = Math.round(now - u.started);
      u.marks.audio = Math.round(now - (heard - u.segments[0].when) * 1000 - u.started);
      u.marks.sound = u.marks.audio + Math.round(1000 * u.soundS); // the first syllable's onset, heard
      setTimeout(() => showProgress(u), 250); // not in the first frames of speech (see speak)
    }
    if (u.done && t >= u.duration - 1e-6) { u.active = false; state.speaking = false; startFade(now); }
  }

  function showProgress(u) {
    if (!u.playing) return;
    let text = `first sound after ${u.marks.sound} ms` +
      (u.marks.mouth !== undefined ? `, the lips moving after ${u.marks.mouth} ms` : "") +
      ` (first part from the server after ${u.marks.firstPart} ms, voice ${u.voice})`;
    if (u.done) {
      const bytes = u.parts.reduce((sum, part) => sum + part.streamBytes, 0);
      text += `; ${u.duration.toFixed(1)} s of speech in ${u.parts.length} parts, the last after ` +
        `${u.marks.lastPart} ms; vertex stream ${(bytes * 8 / u.duration / 1000).toFixed(1)} kbit/s`;
      if (u.late) text += `; ${u.late} parts came late`;
    }
    say(text);
  }

  async function onMessage(u, message) {
    if (!u.active) return;
    if (message.type === "error") throw new Error(message.error);
    if (message.type === "frames") { // the rest of the first part's frames
      if (message.stream) placeFrames(u, await decodeStream(message.stream), message.from_frame);
      return;
    }
    if (message.type !== "part") return;
    const arrived = Math.round(performance.now() - u.started);
    if (message.stream) placeFrames(u, await decodeStream(message.stream), message.from_frame);
    const pcm = wavSamples(fromBase64(message.audio));
    if (!u.active) return;
    schedulePart(u, message, pcm);
    if (message.index === 0) u.marks.scheduled = Math.round(performance.now() - u.started);
    u.parts.push({ index: message.index, arrived, server: message.server_ms, voice: message.voice_ms,
      fromFrame: message.from_frame, frames: message.frames, startSample: message.start_sample,
      samples: message.samples, streamBytes: message.stream ? Math.floor(message.stream.length * 3 / 4) : 0 });
    if (message.index === 0) {
      u.key = message.utt; u.voice = message.voice; u.marks.firstPart = arrived; u.marks.server = message.server_ms;
      u.soundS = message.sound_s; u.marks.prepared = Boolean(message.prepared);
      state.info.sample_rates = { ...(state.info.sample_rates || {}), [$("voice").value]: message.sample_rate };
    }
    if (message.last) {
      u.done = true; u.duration = (message.start_sample + message.samples) / message.sample_rate;
      u.stream.duration = u.duration; u.marks.lastPart = arrived;
      state.lastUtt = message.utt; $("download").disabled = false;
      showProgress(u);
      schedulePrepare(); // for Speak pressed again
    }
  }

  async function readLines(response, handle) {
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

  async function speak() {
    if (!state.sid) { fail("choose a face image first"); return; }
    const text = $("text").value;
    if (!text.trim()) { fail("type some Chinese text first"); return; }
    clearError();
    const started = performance.now();
    stopUtterance(state.utt, started); // Speak while speaking starts afresh
    const ctx = audioContext(voiceRate()); // while the key press or click still counts as the user's gesture
    const u = newUtterance(started, ctx);
    u.lipsAtStart = lipsOf(posHolder.v); // the lips as last drawn, at the click, for the latency mark
    state.utt = u; state.timing = u.marks;
    // Nothing on the page changes at the click: without a GPU every repaint holds up the next frames, and the
    // first sound follows in about a tenth of a second. Only a slow answer is announced.
    setTimeout(() => { if (state.utt === u && !u.playing && u.active) say("speaking…"); }, 250);
    try {
      clearTimeout(prepareTimer); state.preparedKey = null; state.prepared = null; // used now, or not at all
      const response = await postJSON(`/api/s/${state.sid}/speak`, speakBody(text), u.controller.signal);
      u.marks.response = Math.round(performance.now() - started);
      await readLines(response, (message) => onMessage(u, message));
      if (u.active && !u.done) throw new Error("the speech stopped before its end; press Speak again");
    } catch (error) {
      if (u.controller.signal.aborted && state.utt !== u) return; // interrupted by a new Speak
      if ($("error").hidden) fail(error.message); // (an HTTP error is shown already)
      stopUtterance(u, performance.now());
      say("");
    }
  }

  // ------------------------------------------------------------------ the face

  async function loadFace(file) {
    if (!file) return;
    clearError(); say(`fitting the mask to ${file.name}…`);
    const form = new FormData(); form.append("file", file);
    let body;
    try { body = await (await api("/api/face", { method: "POST", body: form })).json(); } catch (_) { say(""); return; }
    const image = new Image();
    image.src = `/api/s/${body.session}/image.png`;
    try { await image.decode(); } catch (_) { fail("the browser cannot show this image"); return; }
    state.sid = body.session; state.width = body.width; state.height = body.height; state.image = image;
    stopUtterance(state.utt, performance.now());
    state.idle = null; state.speech = null; state.utt = null; state.speaking = false; state.expr = null; state.preview = null;
    $("edit-expr").checked = false;
    applyMask(body.mask);
    state.scale = Math.min(1, MAX_CSS / Math.max(body.width, body.height));
    const w = Math.round(body.width * state.scale), h = Math.round(body.height * state.scale);
    // A new canvas each time: a canvas keeps the first kind of context it was given.
    const old = $("gl"), gl = document.createElement("canvas");
    gl.id = "gl"; gl.width = w; gl.height = h; old.replaceWith(gl);
    const overlay = $("overlay"); overlay.width = w; overlay.height = h;
    state.renderer = webglRenderer(gl, image, state.info.triangles) || canvasRenderer(gl, image, state.info.triangles);
    $("drop-hint").hidden = true; $("stage").hidden = false;
    fillExpressions(body.expressions);
    for (const id of ["speak", "undo", "reset", "save-mask", "expr-name"]) $(id).disabled = false;
    $("download").disabled = true;
    updateButtons();
    say(`mask fitted (${body.mask.source}); drawing with ${state.renderer.kind}` +
      `${state.renderer.software ? " without a GPU (the idle face at 15 fps)" : ""}. Type text and press Speak.`);
    await loadIdle();
    state.preparedKey = null; schedulePrepare(); // text typed before the face was chosen
  }

  function applyMask(mask) {
    state.neutral = Float32Array.from(mask.vertices.flat());
    state.box = mask.box; state.angle = mask.angle; state.undo = mask.undo; state.preview = null;
    updateButtons();
  }

  function updateButtons() {
    $("undo").disabled = !state.sid || !state.undo;
  }

  // ------------------------------------------------------------------ editing (paper §5.2 and §2.1)

  function imagePoint(event) {
    const rect = $("overlay").getBoundingClientRect();
    return [(event.clientX - rect.left) / state.scale, (event.clientY - rect.top) / state.scale];
  }
  const unroll = ([x, y]) => {
    const c = Math.cos(state.angle), s = Math.sin(state.angle);
    return [c * x + s * y, -s * x + c * y];
  };

  function nearestVertex(v, p, radius) {
    let best = -1, bestD = radius;
    const movable = state.info.movable;
    for (let i = 0; i < movable.length; i++) {
      if (!movable[i]) continue;
      const d = Math.hypot(v[2 * i] - p[0], v[2 * i + 1] - p[1]);
      if (d < bestD) { best = i; bestD = d; }
    }
    return best;
  }

  let inFlight = false, pending = null;
  async function sendEdit(request) {
    if (inFlight && !request.body.commit) { pending = request; return; }
    inFlight = true;
    try {
      const body = await (await postJSON(`/api/s/${state.sid}/mask/${request.kind}`, request.body)).json();
      if (request.body.commit) { applyMask(body); afterChange(); } else if (state.dragging) {
        state.preview = Float32Array.from(body.vertices.flat());
        if (body.box) state.previewBox = body.box;
      }
    } catch (_) { state.preview = null; } finally {
      inFlight = false;
      if (pending) { const next = pending; pending = null; sendEdit(next); }
    }
  }

  function onPointerDown(event) {
    if (!state.sid) return;
    const p = imagePoint(event), radius = 8 / state.scale;
    if (state.expr) {
      const index = nearestVertex(state.expr, p, radius);
      if (index >= 0) state.dragging = { kind: "expr", index };
    } else if ($("edit-mask").checked) {
      const index = nearestVertex(state.neutral, p, radius);
      const [x, y, w, h] = state.box, q = unroll(p);
      const corners = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]];
      const corner = corners.findIndex(([cx, cy]) => Math.hypot(cx - q[0], cy - q[1]) < 10 / state.scale);
      if (corner >= 0) state.dragging = { kind: "resize", corner, fixed: corners[(corner + 2) % 4] };
      else if (index >= 0) state.dragging = { kind: "vertex", index };
      else if (q[0] > x && q[0] < x + w && q[1] > y && q[1] < y + h) state.dragging = { kind: "move", start: q, box: [...state.box] };
    }
    if (state.dragging) { $("overlay").setPointerCapture(event.pointerId); event.preventDefault(); }
  }

  function dragRequest(event, commit) {
    const d = state.dragging, p = imagePoint(event);
    if (d.kind === "vertex") return { kind: "drag", body: { index: d.index, x: p[0], y: p[1], force: $("force").checked, commit } };
    const q = unroll(p);
    let box;
    if (d.kind === "move") box = [d.box[0] + q[0] - d.start[0], d.box[1] + q[1] - d.start[1], d.box[2], d.box[3]];
    else {
      const x0 = Math.min(q[0], d.fixed[0]), y0 = Math.min(q[1], d.fixed[1]);
      box = [x0, y0, Math.max(8, Math.abs(q[0] - d.fixed[0])), Math.max(8, Math.abs(q[1] - d.fixed[1]))];
    }
    return { kind: "box", body: { x: box[0], y: box[1], w: box[2], h: box[3], commit } };
  }

  function onPointerMove(event) {
    const d = state.dragging;
    if (!d) return;
    if (d.kind === "expr") {
      const p = imagePoint(event);
      state.expr[2 * d.index] = p[0]; state.expr[2 * d.index + 1] = p[1]; // move_vertex: this vertex only
      return;
    }
    sendEdit(dragRequest(event, false));
  }

  function onPointerUp(event) {
    const d = state.dragging;
    if (!d) return;
    if (d.kind !== "expr") {
      pending = null;
      sendEdit(dragRequest(event, true)).finally(() => { state.preview = null; state.previewBox = null; });
    }
    state.dragging = null;
  }

  function fillExpressions(names) {
    const select = $("expr-name");
    select.replaceChildren();
    for (const [group, list] of Object.entries(names)) {
      const optgroup = document.createElement("optgroup"); optgroup.label = group;
      for (const name of list) { const o = document.createElement("option"); o.value = o.textContent = name; optgroup.append(o); }
      select.append(optgroup);
    }
    select.value = "open";
  }

  async function showExpression() {
    const on = $("edit-expr").checked && state.sid;
    for (const id of ["save-expr", "forget-expr"]) $(id).disabled = !on;
    if (!on) { state.expr = null; return; }
    const body = await (await api(`/api/s/${state.sid}/expression/${encodeURIComponent($("expr-name").value)}`)).json();
    state.expr = Float32Array.from(body.vertices.flat()); state.exprName = body.name;
    say(`editing key frame “${body.name}”${body.edited ? " (your edit)" : ""}: drag vertices, then Save expression`);
  }

  async function saveExpression() {
    const vertices = [];
    for (let i = 0; i < state.expr.length; i += 2) vertices.push([state.expr[i], state.expr[i + 1]]);
    const body = await (await postJSON(`/api/s/${state.sid}/expression/${encodeURIComponent(state.exprName)}`, { vertices })).json();
    state.expr = Float32Array.from(body.vertices.flat());
    showPool(body.pool); afterChange();
    say(`saved “${body.name}” into your expression pool; speech now uses it`);
  }

  function showPool(pool) {
    $("pool-list").textContent = pool.length ? `your pool: ${pool.join(", ")}` : "";
    $("download-pool").disabled = !pool.length;
  }

  // ------------------------------------------------------------------ wiring

  async function start() {
    try { state.info = await (await api("/api/info")).json(); } catch (_) { return; }
    prepareMouth();
    for (const name of state.info.emotions) {
      const o = document.createElement("option"); o.value = o.textContent = name; $("emotion").append(o);
    }
    const drop = $("drop");
    $("file").addEventListener("change", (e) => loadFace(e.target.files[0]));
    drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
    drop.addEventListener("dragleave", () => drop.classList.remove("over"));
    drop.addEventListener("drop", (e) => { e.preventDefault(); drop.classList.remove("over"); loadFace(e.dataTransfer.files[0]); });
    $("speak-form").addEventListener("submit", (e) => { e.preventDefault(); speak(); });
    $("text").addEventListener("keydown", (e) => {
      // Enter speaks; Shift+Enter is a new line; Enter that confirms an input-method candidate is left alone.
      if (e.key === "Enter" && !e.shiftKey && !e.isComposing && e.keyCode !== 229) { e.preventDefault(); speak(); }
    });
    for (const id of ["voice", "emotion", "strength", "coarticulation", "blink", "head", "jitter"]) {
      $(id).addEventListener("change", afterChange);
    }
    $("rate").addEventListener("change", schedulePrepare);
    // While an input method composes, the text is not final yet: wait for the composition's end.
    $("text").addEventListener("input", (e) => {
      const many = (e.inputType || "").startsWith("insertFrom") || (e.data || "").length > 1;
      if (!e.isComposing) schedulePrepare(many ? 0 : PREPARE_AFTER_MS);
    });
    $("text").addEventListener("compositionend", () => schedulePrepare(0));
    $("voice").addEventListener("change", () => audioContext(voiceRate()));
    audioContext(voiceRate()); // opened now, so that Speak does not wait for it
    $("download").addEventListener("click", async () => {
      say("rendering the MP4 on the server…");
      try {
        const blob = await (await postJSON(`/api/s/${state.sid}/video`, { utt: state.lastUtt })).blob();
        download(blob, "imagetalk.mp4"); say(`video downloaded (${(blob.size / 1024).toFixed(0)} kB)`);
      } catch (_) { say(""); }
    });
    $("undo").addEventListener("click", async () => { try { applyMask(await (await api(`/api/s/${state.sid}/mask/undo`, { method: "POST" })).json()); afterChange(); } catch (_) { /* shown */ } });
    $("reset").addEventListener("click", async () => { try { applyMask(await (await api(`/api/s/${state.sid}/mask/reset`, { method: "POST" })).json()); afterChange(); } catch (_) { /* shown */ } });
    $("save-mask").addEventListener("click", async () => { try { download(await (await api(`/api/s/${state.sid}/mask.json`)).blob(), "face.mask.json"); } catch (_) { /* shown */ } });
    $("mask-file").addEventListener("change", async (e) => {
      const file = e.target.files[0]; e.target.value = "";
      if (!file || !state.sid) return;
      const form = new FormData(); form.append("file", file);
      try { applyMask(await (await api(`/api/s/${state.sid}/mask.json`, { method: "POST", body: form })).json()); clearError(); say(`mask loaded from ${file.name}`); afterChange(); } catch (_) { /* shown */ }
    });
    $("edit-expr").addEventListener("change", () => showExpression().catch(() => {}));
    $("expr-name").addEventListener("change", () => showExpression().catch(() => {}));
    $("save-expr").addEventListener("click", () => saveExpression().catch(() => {}));
    $("forget-expr").addEventListener("click", async () => {
      try { showPool((await (await api(`/api/s/${state.sid}/expression/${encodeURIComponent(state.exprName)}`, { method: "DELETE" })).json()).pool); await showExpression(); afterChange(); } catch (_) { /* shown */ }
    });
    $("download-pool").addEventListener("click", async () => { try { download(await (await api(`/api/s/${state.sid}/pool.json`)).blob(), "my_expressions.json"); } catch (_) { /* shown */ } });
    const overlay = $("overlay");
    overlay.addEventListener("pointerdown", onPointerDown);
    overlay.addEventListener("pointermove", onPointerMove);
    overlay.addEventListener("pointerup", onPointerUp);
    overlay.addEventListener("pointercancel", () => { state.dragging = null; state.preview = null; });
    $("edit-mask").addEventListener("change", () => overlay.classList.toggle("editing", $("edit-mask").checked));
    requestAnimationFrame(frame);
    state.ready = true;
    say("drop or choose a face image to begin");
  }

  start();
})();

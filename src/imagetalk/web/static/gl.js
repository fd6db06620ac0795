// The face renderers: the Talk Mask's triangles, textured with the picture and warped to the positions
// given, plus the mouth interior. WebGL when the browser has it, else a 2D canvas.
//
// createRenderer(canvas, image, triangles, width, height, crop) → { kind, software, draw(pos, uv, mouth, eyes, depth) }:
// `pos` the vertices in image pixels, `uv` their texture coordinates, `mouth` what Mouth.state gives:
// { fan, alpha, interior }. WebGL paints the interior as the video does (interior.js) when the server sent
// its numbers (`interior`, else the fan); the 2D canvas draws `fan`, a dark triangle fan in image pixels (or
// null) with opacity `alpha`. `eyes`: { pos, base, params, gaze } (the mask's `eyes` from the server, the
// gaze in degrees) or null: WebGL paints the lids and the moving irises as the video does (eyes.js); the 2D
// canvas leaves them to the warp. `depth`: { params, turn } (the mask's `head` from the server, the head's
// [yaw, pitch] in degrees) or null: WebGL draws the mesh with a depth test, so where triangles overlap the
// nearer shows, as the video's depth order (render/warp.py) does; the 2D canvas draws in the mask's order. `crop` ([x0, y0, x1, y1], image pixels; the whole image if
// absent) is the part of the picture the canvas shows, as `--frame` crops a video. `software`: drawn without a GPU (each frame then costs much
// of a core, and the idle face is drawn less often).

const VERTEX_SHADER = `
  attribute vec2 aPos; attribute vec2 aUv; uniform vec2 uOrigin; uniform vec2 uSize; varying vec2 vUv;
  void main() {
    vec2 c = (aPos - uOrigin + 0.5) / uSize * 2.0 - 1.0; gl_Position = vec4(c.x, -c.y, 0.0, 1.0); vUv = aUv;
  }`;
// The mesh's vertex shader: VERTEX_SHADER with a z for the depth test, the neutral vertex (its texture
// coordinate) turned in depth as animate/head.py's turn_in_depth and order_depth turn it. `aDepth`: the
// vertex's depth and weight; `uTurn`: cos and sin of the yaw, then of the pitch; the guard ring lies at
// `uBack`, behind the face. Depths from uPivot.z - R to uBack = uPivot.z + R map into the clip range.
const MESH_SHADER = `
  attribute vec2 aPos; attribute vec2 aUv; attribute vec2 aDepth; varying vec2 vUv;
  uniform vec2 uOrigin; uniform vec2 uSize; uniform vec2 uImage; uniform vec3 uPivot; uniform float uBack;
  uniform vec4 uTurn;
  void main() {
    vec2 c = (aPos - uOrigin + 0.5) / uSize * 2.0 - 1.0; vUv = aUv;
    vec2 p = aUv * uImage - 0.5 - uPivot.xy;
    float d = aDepth.x, w = aDepth.y, z = d - uPivot.z;
    z = p.x * uTurn.y + z * uTurn.x;
    z = p.y * uTurn.w + z * uTurn.z;
    float turned = d + w * (z + uPivot.z - d);
    float order = turned + (1.0 - w) * (uBack - turned);
    float range = max(uBack - uPivot.z, 1.0);
    gl_Position = vec4(c.x, -c.y, clamp(0.999 * (order - uPivot.z) / range, -1.0, 1.0), 1.0);
  }`;
const TEXTURE_SHADER = `
  precision mediump float; uniform sampler2D uTex; varying vec2 vUv;
  void main() { gl_FragColor = texture2D(uTex, vUv); }`;
const COLOUR_SHADER = `
  precision mediump float; uniform vec4 uColour; varying vec2 vUv;
  void main() { gl_FragColor = uColour; }`;

import { deleteEyeTextures, EYE_SHADER, eyeFrame, eyeTextures, paintEye } from "./eyes.js";
import { interiorFrame, interiorShader, setFaceUniforms, setFrameUniforms } from "./interior.js";

function compile(gl, vertexSource, fragmentSource) {
  const program = gl.createProgram();
  for (const [type, source] of [[gl.VERTEX_SHADER, vertexSource], [gl.FRAGMENT_SHADER, fragmentSource]]) {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source); gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(shader));
    gl.attachShader(program, shader);
  }
  gl.bindAttribLocation(program, 0, "aPos"); gl.bindAttribLocation(program, 1, "aUv");
  gl.bindAttribLocation(program, 2, "aDepth");
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
  return program;
}

const cropOf = (crop, width, height) => {
  const [x0, y0, x1, y1] = crop || [0, 0, width, height];
  return { x0, y0, w: x1 - x0, h: y1 - y0 };
};

function webglRenderer(canvas, image, triangles, width, height, crop) {
  // Drawn without a GPU? A context the browser itself calls slow is refused at first; Chromium's SwiftShader
  // is not (headless Chromium draws with it), so the renderer's name is asked too.
  const options = { preserveDrawingBuffer: true, premultipliedAlpha: false, antialias: true, depth: true };
  let gl = canvas.getContext("webgl", { ...options, failIfMajorPerformanceCaveat: true }), software = false;
  if (!gl) { gl = canvas.getContext("webgl", options); software = true; }
  if (!gl) return null;
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  software = software || /swiftshader|llvmpipe|softpipe|software|basic render/i.test(name);
  const textured = compile(gl, VERTEX_SHADER, TEXTURE_SHADER);
  const coloured = compile(gl, VERTEX_SHADER, COLOUR_SHADER);
  const meshed = compile(gl, MESH_SHADER, TEXTURE_SHADER);
  const texture = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, texture);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB, gl.RGB, gl.UNSIGNED_BYTE, image);
  for (const [key, value] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
    [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]]) gl.texParameteri(gl.TEXTURE_2D, key, value);
  const index = gl.createBuffer();
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, index);
  gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint16Array(triangles.flat()), gl.STATIC_DRAW);
  const count = triangles.length * 3;
  const positions = gl.createBuffer(), uvs = gl.createBuffer(), mouth = gl.createBuffer(), depths = gl.createBuffer();
  // The face's depth and weight per vertex, uploaded when a new mask's numbers come (null: none yet).
  let depthParams = null;
  const setDepth = (depth, vertices) => {
    const params = depth && depth.params && depth.params.depth.length === vertices ? depth.params : null;
    if (params && params !== depthParams) {
      const values = new Float32Array(2 * vertices);
      params.depth.forEach((d, i) => { values[2 * i] = d; values[2 * i + 1] = params.weight[i]; });
      gl.bindBuffer(gl.ARRAY_BUFFER, depths); gl.bufferData(gl.ARRAY_BUFFER, values, gl.STATIC_DRAW);
    }
    depthParams = params || depthParams;
    const [yaw, pitch] = (params && depth.turn) || [0, 0], rad = Math.PI / 180;
    gl.uniform2f(gl.getUniformLocation(meshed, "uImage"), width, height);
    gl.uniform4f(gl.getUniformLocation(meshed, "uTurn"), Math.cos(yaw * rad), Math.sin(yaw * rad),
      Math.cos(pitch * rad), Math.sin(pitch * rad));
    if (params) {
      gl.uniform3f(gl.getUniformLocation(meshed, "uPivot"), ...params.pivot);
      gl.uniform1f(gl.getUniformLocation(meshed, "uBack"), params.back);
      gl.bindBuffer(gl.ARRAY_BUFFER, depths);
      gl.enableVertexAttribArray(2); gl.vertexAttribPointer(2, 2, gl.FLOAT, false, 0, 0);
    } else {
      // No depth: every vertex at the same z, and the later triangle wins where two overlap, as before.
      gl.uniform3f(gl.getUniformLocation(meshed, "uPivot"), 0, 0, 0);
      gl.uniform1f(gl.getUniformLocation(meshed, "uBack"), 0);
      gl.disableVertexAttribArray(2); gl.vertexAttrib2f(2, 0, 0);
    }
  };
  // The whole picture first, unwarped: the mesh covers only the head and its guard ring.
  const W = width - 0.5, H = height - 0.5, view = cropOf(crop, width, height);
  const place = (program) => {
    gl.uniform2f(gl.getUniformLocation(program, "uOrigin"), view.x0, view.y0);
    gl.uniform2f(gl.getUniformLocation(program, "uSize"), view.w, view.h);
  };
  const quadPos = gl.createBuffer(), quadUv = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, quadPos);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-0.5, -0.5, W, -0.5, -0.5, H, W, H]), gl.STATIC_DRAW);
  gl.bindBuffer(gl.ARRAY_BUFFER, quadUv);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([0, 0, 1, 0, 0, 1, 1, 1]), gl.STATIC_DRAW);
  // The interior's program is made for the first face numbers seen (its arrays' lengths are the mask's).
  // A driver that cannot compile it keeps the dark fan (false: not painted).
  let painter = null, painted = null;
  const prepare = (params) => {
    if (painter === false || !params) return painter;
    try { painter = painter || compile(gl, VERTEX_SHADER, interiorShader(params)); } catch (error) {
      console.warn(`the mouth interior's shader: ${error.message}`); painter = false;
    }
    return painter;
  };
  const paintInterior = (state) => {
    if (!prepare(state.params)) return false;
    if (painted !== state.params) {
      gl.useProgram(painter); setFaceUniforms(gl, painter, state.params, width, height);
      painted = state.params;
    }
    const frame = interiorFrame(state, view, canvas.width, canvas.height);
    if (!frame) return true;
    gl.useProgram(painter); place(painter); setFrameUniforms(gl, painter, frame, canvas.height);
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.bindBuffer(gl.ARRAY_BUFFER, mouth); gl.bufferData(gl.ARRAY_BUFFER, frame.quad, gl.DYNAMIC_DRAW);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
    gl.disableVertexAttribArray(1); gl.vertexAttrib2f(1, 0, 0);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    gl.disable(gl.BLEND);
    return true;
  };
  // The eyes' program and each face's textures (decoded from the server's PNGs, so ready a little later:
  // until then the warp shows the eyes). Their columns come as float texels (OES_texture_float); without it
  // the eyes are left to the warp.
  const floats = !!gl.getExtension("OES_texture_float");
  let eyeProgram = null, eyeSet = null;
  const prepareEyes = (params) => {
    if (!params || !floats || eyeProgram === false) return null;
    try { eyeProgram = eyeProgram || compile(gl, VERTEX_SHADER, EYE_SHADER); } catch (error) {
      console.warn(`the eyes' shader: ${error.message}`); eyeProgram = false; return null;
    }
    if (!eyeSet || eyeSet.params !== params) {
      if (eyeSet) { const old = eyeSet; old.ready.then(() => deleteEyeTextures(gl, old.textures)); }
      const set = { params, textures: null };
      set.ready = eyeTextures(gl, params).then((made) => { set.textures = made; })
        .catch((error) => console.warn(`the eyes' images: ${error.message}`));
      eyeSet = set;
    }
    return eyeSet;
  };
  const eyeQuad = gl.createBuffer();
  const paintEyes = (state) => {
    const set = prepareEyes(state.params);
    if (!set || !set.textures) return;
    gl.enable(gl.BLEND); gl.blendFuncSeparate(gl.ONE, gl.ONE_MINUS_SRC_ALPHA, gl.ZERO, gl.ONE);
    state.params.forEach((eye, i) => {
      const frame = eye && set.textures[i] && eyeFrame(eye, state.pos, state.base, state.gaze, view, canvas.width, canvas.height);
      if (!frame) return;
      paintEye(gl, eyeProgram, eye, frame, set.textures[i], canvas.height, [width, height]);
      place(eyeProgram);
      gl.bindBuffer(gl.ARRAY_BUFFER, eyeQuad); gl.bufferData(gl.ARRAY_BUFFER, frame.quad, gl.DYNAMIC_DRAW);
      gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
      gl.disableVertexAttribArray(1); gl.vertexAttrib2f(1, 0, 0);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    });
    gl.disable(gl.BLEND);
  };
  return {
    kind: "webgl", software,
    // Compiling the interior's shader takes a while without a GPU: done when the face is shown, not at the
    // first frame that opens the mouth (it would stall that frame).
    prepare(params) { prepare(params); },
    prepareEyes(params) { prepareEyes(params); },
    // Whether the eyes of `params` are painted (their images decoded).
    eyesReady(params) { return !!(eyeSet && eyeSet.params === params && eyeSet.textures); },
    draw(pos, uv, { fan: mouthFan, alpha, interior } = {}, eyes = null, depth = null) {
      gl.viewport(0, 0, canvas.width, canvas.height);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, texture);
      gl.clearColor(0, 0, 0, 1); gl.clearDepth(1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.useProgram(textured);
      place(textured);
      gl.enableVertexAttribArray(0); gl.enableVertexAttribArray(1);
      gl.bindBuffer(gl.ARRAY_BUFFER, quadPos); gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, quadUv); gl.vertexAttribPointer(1, 2, gl.FLOAT, false, 0, 0);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
      gl.bindBuffer(gl.ARRAY_BUFFER, positions); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.DYNAMIC_DRAW);
      gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, uvs); gl.bufferData(gl.ARRAY_BUFFER, uv, gl.DYNAMIC_DRAW);
      gl.enableVertexAttribArray(1); gl.vertexAttribPointer(1, 2, gl.FLOAT, false, 0, 0);
      gl.useProgram(meshed); place(meshed); setDepth(depth, pos.length / 2);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, index);
      // As the video's depth order: the folded triangles (turned over: they show the surface's back) go
      // beneath, drawn first without the depth test (so they write no depth), then the others by depth,
      // the nearer winning where two overlap (LEQUAL: the later of two at one depth, as the video's stable
      // order). The mask's triangles are counter-clockwise on the canvas, GL's front faces.
      gl.enable(gl.CULL_FACE); gl.cullFace(gl.FRONT);
      gl.drawElements(gl.TRIANGLES, count, gl.UNSIGNED_SHORT, 0);
      gl.cullFace(gl.BACK); gl.enable(gl.DEPTH_TEST); gl.depthFunc(gl.LEQUAL);
      gl.drawElements(gl.TRIANGLES, count, gl.UNSIGNED_SHORT, 0);
      // The mouth interior and the eyes paint over the warp as before, without the depth test.
      gl.disable(gl.DEPTH_TEST); gl.disable(gl.CULL_FACE); gl.disableVertexAttribArray(2);
      if (interior && paintInterior(interior)) { /* painted as the video paints it */ }
      else if (mouthFan && alpha > 0) {
        gl.useProgram(coloured);
        place(coloured);
        gl.uniform4f(gl.getUniformLocation(coloured, "uColour"), 0.16, 0.04, 0.05, alpha);
        gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
        gl.bindBuffer(gl.ARRAY_BUFFER, mouth); gl.bufferData(gl.ARRAY_BUFFER, mouthFan, gl.DYNAMIC_DRAW);
        gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
        gl.disableVertexAttribArray(1); gl.vertexAttrib2f(1, 0, 0);
        gl.drawArrays(gl.TRIANGLE_FAN, 0, mouthFan.length / 2);
        gl.disable(gl.BLEND);
      }
      if (eyes) paintEyes(eyes);
    },
  };
}

// Without WebGL: every triangle drawn as a clipped affine drawImage.
function canvasRenderer(canvas, image, triangles, width, height, crop) {
  const ctx = canvas.getContext("2d"), view = cropOf(crop, width, height);
  return {
    kind: "2d", software: true,
    prepare() {}, prepareEyes() {}, eyesReady() { return false; },
    draw(pos, uv, { fan: mouthFan, alpha } = {}) {
      const s = canvas.width / view.w, W = width, H = height, ox = view.x0, oy = view.y0;
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.drawImage(image, ox, oy, view.w, view.h, 0, 0, canvas.width, canvas.height);
      for (const [a, b, c] of triangles) {
        const u0 = uv[2 * a] * W, v0 = uv[2 * a + 1] * H, u1 = uv[2 * b] * W, v1 = uv[2 * b + 1] * H;
        const u2 = uv[2 * c] * W, v2 = uv[2 * c + 1] * H;
        const x0 = (pos[2 * a] - ox) * s, y0 = (pos[2 * a + 1] - oy) * s;
        const x1 = (pos[2 * b] - ox) * s, y1 = (pos[2 * b + 1] - oy) * s;
        const x2 = (pos[2 * c] - ox) * s, y2 = (pos[2 * c + 1] - oy) * s;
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
        for (let i = 2; i < mouthFan.length; i += 2) ctx.lineTo((mouthFan[i] - ox) * s, (mouthFan[i + 1] - oy) * s);
        ctx.closePath(); ctx.fill();
      }
    },
  };
}

export function createRenderer(canvas, image, triangles, width, height, crop) {
  return webglRenderer(canvas, image, triangles, width, height, crop)
    || canvasRenderer(canvas, image, triangles, width, height, crop);
}

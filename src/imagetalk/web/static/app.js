// Image Talk in the browser: draws the Talk Mask warp with WebGL (or a 2D canvas fallback), driven by the
// vertex stream the server sends, in time with the sound's own clock (Web Audio).
//
// This module wires the page together; the parts are
//   api.js      every request to the server
//   stream.js   the vertex stream and the NDJSON lines
//   audio.js    Web Audio: the parts back to back, and the clock the lips follow
//   motion.js   the idle loop, and the fade of a switch between idle and speech
//   speech.js   Speak: one utterance streamed, played and followed
//   prepare.js  the first part made while the text is typed
//   gl.js       the renderers (WebGL, 2D canvas); mouth.js the mouth's interior and the lips' mark
//   stage.js    the canvases and the frame loop
//   editor.js   the mask and expression editors; faces.js the choice of face in a group photo
//   debug.js    the switches for comparisons (window.imagetalkDebug, ?debug=1)
//   ui.js       the status and error lines, downloads, the settings form

import * as api from "./api.js";
import { Sound } from "./audio.js";
import { debugRequested, showDebugSwitches } from "./debug.js";
import { Editor } from "./editor.js";
import { showFaces } from "./faces.js";
import { Motion } from "./motion.js";
import { Mouth } from "./mouth.js";
import { PREPARE_AFTER_MS, Preparer } from "./prepare.js";
import { Speaker } from "./speech.js";
import { Stage, stageScale } from "./stage.js";
import { decodeStream } from "./stream.js";
import { $, clearError, download, fail, lifeSettings, say, voiceName } from "./ui.js";

let page = null; // the parts below, once the server's info is in
let face = null; // { sid, width, height, crop, scale, image }: the face shown, and the part of it framed
let ready = false;

// ------------------------------------------------------------------ window.imagetalk: a read-only view for tests and the curious

const view = {};
const fields = {
  ready: () => ready, info: () => page?.info ?? null,
  sid: () => face?.sid ?? null, width: () => face?.width ?? 0, height: () => face?.height ?? 0,
  scale: () => face?.scale ?? 1, image: () => face?.image ?? null, crop: () => face?.crop ?? null,
  renderer: () => page?.stage.renderer ?? null, frames: () => page?.stage.frames ?? 0,
  drawnAt: () => page?.stage.drawnAt ?? 0,
  eyesReady: () => !!page?.stage.renderer?.eyesReady(page.editor.eyes),
  neutral: () => page?.editor.neutral ?? null, preview: () => page?.editor.preview ?? null,
  box: () => page?.editor.box ?? null, irises: () => page?.editor.irises ?? null, angle: () => page?.editor.angle ?? 0, undo: () => page?.editor.undo ?? 0,
  dragging: () => page?.editor.dragging ?? null, expr: () => page?.editor.expr ?? null,
  exprName: () => page?.editor.exprName ?? "", exprGaze: () => page?.editor.exprGaze() ?? [0, 0],
  gaze: () => page?.stage.gaze ?? [0, 0],
  idle: () => page?.motion.idle ?? null, idleStart: () => page?.motion.idleStart ?? 0,
  shown: () => page?.motion.shown ?? null,
  utt: () => page?.speaker.utt ?? null, speaking: () => page?.speaker.speaking ?? false,
  speech: () => page?.speaker.speech ?? null, lastUtt: () => page?.speaker.lastUtt ?? null,
  timing: () => page?.speaker.timing ?? null, sound: () => page?.sound,
  preparedKey: () => page?.preparer.key ?? null, prepared: () => page?.preparer.prepared ?? null,
};
for (const [name, get] of Object.entries(fields)) Object.defineProperty(view, name, { get, enumerable: true });
// For tests: draw the mask at `vertices` ([[x, y], ...], image pixels) with the tongue at `tongue` and the eyes
// turned by `gaze` ([x, y] degrees), and give back the canvas's RGB in the box [x0, y0, x1, y1] (canvas pixels),
// row by row; `fan`: the old dark fan instead of the interior; `eyes` false: the eyes left to the warp; `head`:
// the head's [yaw, pitch] degrees for the depth test (null: no depth test, the mask's order). The frame loop
// draws over it at its next frame, so the pixels are read at once.
view.drawPose = (vertices, tongue, [x0, y0, x1, y1], fan = false, gaze = [0, 0], eyes = true, head = [0, 0]) => {
  const stage = page.stage, base = page.editor.base(), pos = Float32Array.from(vertices.flat());
  const uv = pos.map((v, i) => (base[i] + 0.5) / (i % 2 ? face.height : face.width));
  const eyeState = eyes && page.editor.eyes ? { pos, base, params: page.editor.eyes, gaze } : null;
  const depth = head && page.editor.head ? { params: page.editor.head, turn: head } : null;
  stage.renderer.draw(pos, uv, page.mouth.state(pos, base, fan ? null : page.editor.mouth, tongue), eyeState, depth);
  const copy = document.createElement("canvas");
  copy.width = x1 - x0; copy.height = y1 - y0;
  copy.getContext("2d").drawImage(document.getElementById("gl"), x0, y0, copy.width, copy.height, 0, 0, copy.width, copy.height);
  const rgba = copy.getContext("2d").getImageData(0, 0, copy.width, copy.height).data;
  return Array.from(rgba.filter((_, i) => i % 4 !== 3));
};
window.imagetalk = view;

// ------------------------------------------------------------------ the parts

function build(info) {
  const sound = new Sound(info.sample_rates || {});
  const motion = new Motion();
  const mouth = new Mouth(info.groups);
  const parts = { info, sound, motion, mouth };
  parts.preparer = new Preparer({
    text: () => $("text").value, busy: () => parts.speaker.making(), maxText: info.max_text });
  parts.editor = new Editor({ info, onChange: afterChange, speaking: () => parts.speaker?.speaking ?? false });
  parts.speaker = new Speaker({
    sound, motion, mouth, lastDrawn: () => parts.stage.lastDrawn(),
    onSpeak: () => parts.preparer.cancel(),
    onDone: () => { $("download").disabled = false; parts.preparer.schedule(); },
    onRecording: showRecording,
  });
  parts.stage = new Stage({ motion, speaker: parts.speaker, editor: parts.editor, mouth });
  return parts;
}

async function loadIdle() {
  if (!face) return;
  const body = await api.idleStream(face.sid, lifeSettings());
  const stream = await decodeStream(body.stream);
  page.motion.setIdle(stream, performance.now());
}

// The face or a setting changed: a new idle loop, and the text's first part made again.
let idleTimer = 0;
function afterChange() {
  clearTimeout(idleTimer); idleTimer = setTimeout(() => loadIdle().catch(() => {}), 150);
  page.preparer.invalidate(); page.preparer.schedule();
}

// The part of the picture shown: `crop` ([x0, y0, x1, y1], image pixels), the largest it fits on screen.
function frameFace(crop) {
  face.crop = crop;
  face.scale = stageScale(crop[2] - crop[0], crop[3] - crop[1]);
}

// The "frame" control: the face, the bust or the whole image (as `--frame` crops a video). The crop is the
// mask's as it is now, and stays while the face moves.
function reframe() {
  if (!face || !page.editor.frames) return;
  frameFace(page.editor.frames[$("frame").value]);
  page.editor.setView(face);
  page.stage.show(face, face.image, page.info.triangles);
}

async function loadFace(file) {
  if (!file) return;
  clearError(); say(`fitting the mask to ${file.name}…`);
  let body;
  try { body = await api.uploadFace(file); } catch (_) { say(""); return; }
  const image = new Image();
  image.src = api.imageUrl(body.session);
  try { await image.decode(); } catch (_) { fail("the browser cannot show this image"); return; }
  face = { sid: body.session, width: body.width, height: body.height, image };
  $("frame").value = body.mask.frame;
  frameFace(body.mask.frames[body.mask.frame]);
  page.speaker.setFace(face.sid);
  page.motion.clearIdle();
  page.editor.setFace(face, body.mask, body.expressions);
  page.preparer.setFace(face.sid);
  const renderer = page.stage.show(face, image, page.info.triangles);
  $("drop-hint").hidden = true; $("stage").hidden = false;
  for (const id of ["speak", "undo", "reset", "save-mask", "expr-name", "frame", "audio-file"]) $(id).disabled = false;
  $("download").disabled = true;
  page.editor.updateButtons();
  say(`mask fitted (${body.mask.source}); drawing with ${renderer.kind}` +
    `${renderer.software ? " without a GPU (the idle face at 15 fps)" : ""}. Type text and press Speak.`);
  showFaces(face, body.faces, (mask) => { page.editor.apply(mask); afterChange(); });
  await loadIdle();
  page.preparer.invalidate(); page.preparer.schedule(); // text typed before the face was chosen
}

// ------------------------------------------------------------------ wiring

// ------------------------------------------------------------------ the user's own recording (docs/web.md)

const RECORDING_NAMES = /\.(wav|mp3|m4a|aac|flac|ogg|oga|opus|mp4|m4v|mov|webm|mkv)$/i;
const isRecording = (file) => /^(audio|video)\//.test(file.type) || RECORDING_NAMES.test(file.name);

// Spoken with the text box as its transcript if "the text is what it says" is ticked, else recognised.
function speakRecording(file) {
  if (!file) return;
  if (!face) { fail("choose a face image first, then the recording"); return; }
  const limit = page.info.max_upload;
  if (file.size > limit) { fail(`the recording is larger than ${limit / (1024 * 1024)} MB; choose a smaller file`); return; }
  $("recording-note").textContent = "";
  $("respeak").disabled = false;
  page.speaker.speakRecording(file, $("use-transcript").checked ? $("text").value : "");
}

// The words heard go into the text box, to be corrected and sent again as the transcript.
function showRecording({ match, heard }) {
  if (heard !== null) {
    $("text").value = heard; $("use-transcript").checked = true;
    $("recording-note").textContent = `heard: ${heard}. Correct the text if need be, then speak the recording again.`;
  } else {
    $("recording-note").textContent = `the transcript matches the recording (${match.toFixed(2)} of 1).`;
  }
}

// A file dropped anywhere on the page: a recording is spoken, anything else is taken for a face image.
function dropped(file) {
  if (!file) return;
  if (isRecording(file)) speakRecording(file); else loadFace(file);
}

function wireFace() {
  const drop = $("drop");
  $("frame").addEventListener("change", reframe);
  $("file").addEventListener("change", (e) => loadFace(e.target.files[0]));
  $("audio-file").addEventListener("change", (e) => { const file = e.target.files[0]; e.target.value = ""; speakRecording(file); });
  $("respeak").addEventListener("click", () => speakRecording(page.speaker.recording));
  drop.addEventListener("dragover", () => drop.classList.add("over"));
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  // On the whole page, so that a file dropped beside the face is not opened by the browser instead.
  document.addEventListener("dragover", (e) => e.preventDefault());
  document.addEventListener("drop", (e) => { e.preventDefault(); drop.classList.remove("over"); dropped(e.dataTransfer.files[0]); });
}

function wireSpeech() {
  const { speaker, preparer, sound } = page, speak = () => speaker.speak();
  $("speak-form").addEventListener("submit", (e) => { e.preventDefault(); speak(); });
  $("text").addEventListener("keydown", (e) => {
    // Enter speaks; Shift+Enter is a new line; Enter that confirms an input-method candidate is left alone.
    if (e.key === "Enter" && !e.shiftKey && !e.isComposing && e.keyCode !== 229) { e.preventDefault(); speak(); }
  });
  for (const id of ["voice", "emotion", "strength", "coarticulation", "blink", "head", "jitter"]) {
    $(id).addEventListener("change", afterChange);
  }
  $("rate").addEventListener("change", () => preparer.schedule(0)); // a slider let go: prepared at once
  // While an input method composes, the text is not final yet: wait for the composition's end.
  $("text").addEventListener("input", (e) => {
    const many = (e.inputType || "").startsWith("insertFrom") || (e.data || "").length > 1;
    if (!e.isComposing) preparer.schedule(many ? 0 : PREPARE_AFTER_MS);
  });
  $("text").addEventListener("compositionend", () => preparer.schedule(0));
  $("voice").addEventListener("change", () => sound.open(voiceName(), speaker.active()));
  // The chosen voice says its sample line (the server's, naming its kind), as Speak says a text.
  $("voice-sample").addEventListener("click", () => speaker.speak((page.info.voice_samples || {})[voiceName()]));
  sound.open(voiceName(), speaker.active()); // opened now, so that Speak does not wait for it
  $("download").addEventListener("click", async () => {
    say("rendering the MP4 on the server…");
    try {
      const blob = await api.video(face.sid, speaker.lastUtt, $("frame").value); // framed as on the page
      download(blob, "imagetalk.mp4"); say(`video downloaded (${(blob.size / 1024).toFixed(0)} kB)`);
    } catch (_) { say(""); }
  });
}

function wireEditor() {
  const { editor } = page, overlay = $("overlay"), quietly = (promise) => promise.catch(() => {});
  $("undo").addEventListener("click", () => editor.undoEdit());
  $("reset").addEventListener("click", () => editor.resetEdit());
  $("save-mask").addEventListener("click", () => editor.saveMaskFile());
  $("mask-file").addEventListener("change", (e) => {
    const file = e.target.files[0]; e.target.value = "";
    editor.loadMaskFile(file);
  });
  $("edit-expr").addEventListener("change", () => quietly(editor.showExpression()));
  $("expr-name").addEventListener("change", () => quietly(editor.showExpression()));
  $("save-expr").addEventListener("click", () => quietly(editor.saveExpression()));
  $("forget-expr").addEventListener("click", () => editor.forgetExpression());
  $("download-pool").addEventListener("click", () => editor.downloadPool());
  editor.attach(overlay);
  $("edit-mask").addEventListener("change", () => overlay.classList.toggle("editing", $("edit-mask").checked));
}

// The paper's names for the two coarticulation methods (section 4.2).
const METHOD_LABELS = { continuous: "continuous (b)", neutral: "neutral (a)" };

// The voice chooser: one <optgroup> per group the server sends (women, men, children, then the voices that
// are not neural), each voice labelled with who it is and whether commercial use is allowed.
function voiceGroups(info) {
  const label = (name) => (info.voice_labels || {})[name] || name;
  if (!info.voice_groups) return info.voices.map((name) => new Option(label(name), name));
  return info.voice_groups.map((group) => {
    const element = document.createElement("optgroup");
    element.label = group.title; element.dataset.group = group.key;
    element.append(...group.voices.map((name) => new Option(label(name), name)));
    return element;
  });
}

// The voices, methods and ranges come from the server, which reads them from the settings' own
// declarations: the page repeats no default and no bound.
function applyChoices(info) {
  const options = (names, label) => names.map((name) => new Option(label(name), name));
  $("voice").replaceChildren(...voiceGroups(info));
  $("voice").value = info.voices[0]; // the default, wherever its group is
  $("coarticulation").replaceChildren(...options(info.coarticulation, (name) => METHOD_LABELS[name] || name));
  $("emotion").append(...options(info.emotions, (name) => name));
  for (const [name, range] of Object.entries(info.ranges || {})) {
    const input = $(name);
    if (input) Object.assign(input, { min: range.low, max: range.high, value: range.default });
  }
}

async function start() {
  if (debugRequested()) showDebugSwitches($("controls"));
  let info;
  try { info = await api.serverInfo(); } catch (_) { return; }
  page = build(info);
  applyChoices(info);
  wireFace();
  wireSpeech();
  wireEditor();
  page.stage.start();
  ready = true;
  say("drop or choose a face image to begin");
}

start();

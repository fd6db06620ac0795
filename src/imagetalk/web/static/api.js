// Every request the page makes, in one place (the routes are in imagetalk/web/app.py and docs/web.md):
// a route that changes is one edit here. Each function resolves to the parsed answer (JSON or a Blob);
// a failure is shown on the page's error line and then thrown (callers only stop what they were doing).

import { fail } from "./ui.js";

const face = (sid) => `/api/s/${encodeURIComponent(sid)}`;
const named = (name) => encodeURIComponent(name);

async function request(path, options = {}) {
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

const jsonBody = (body, signal) => ({
  method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body), signal });
const fileBody = (file) => { const form = new FormData(); form.append("file", file); return { method: "POST", body: form }; };
const json = async (path, options) => (await request(path, options)).json();
const blob = async (path, options) => (await request(path, options)).blob();

// ------------------------------------------------------------------ the server and the face

export const serverInfo = () => json("/api/info");
export const uploadFace = (file) => json("/api/face", fileBody(file));
export const imageUrl = (sid) => `${face(sid)}/image.png`;
/** Fit the mask to face `index` of the upload's `faces` (numbered as `imagetalk say --face`). */
export const chooseFace = (sid, index) => json(`${face(sid)}/face`, jsonBody({ index }));
export const idleStream = (sid, life) => json(`${face(sid)}/idle`, jsonBody(life));

// ------------------------------------------------------------------ speech

/** The NDJSON answer (one line per part as it is made), as a Response whose body is read as it arrives. */
export const speak = (sid, body, signal) => request(`${face(sid)}/speak`, jsonBody(body, signal));

/** The user's own recording spoken: the same NDJSON answer; `body` holds the settings and the transcript `text`. */
export function speakRecording(sid, file, body, signal) {
  const form = new FormData();
  form.append("file", file); form.append("request", JSON.stringify(body));
  return request(`${face(sid)}/speak/recording`, { method: "POST", body: form, signal });
}

/** Has the first part made in advance; `key` is the JSON text of exactly the body Speak will send.
 * Not shown when it fails (it is only a head start): resolves to whether the server took it. */
export async function prepareSpeech(sid, key) {
  const response = await fetch(`${face(sid)}/speak/prepare`, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: key });
  return response.ok;
}

export const video = (sid, utt, frame) => blob(`${face(sid)}/video`, jsonBody({ utt, frame }));

// ------------------------------------------------------------------ the mask (paper §5.2)

/** `kind`: "drag" (a vertex) or "box". */
export const editMask = (sid, kind, body) => json(`${face(sid)}/mask/${kind}`, jsonBody(body));
export const undoMask = (sid) => json(`${face(sid)}/mask/undo`, { method: "POST" });
export const resetMask = (sid) => json(`${face(sid)}/mask/reset`, { method: "POST" });
export const maskFile = (sid) => blob(`${face(sid)}/mask.json`);
export const loadMaskFile = (sid, file) => json(`${face(sid)}/mask.json`, fileBody(file));

// ------------------------------------------------------------------ expressions (paper §2.1)

export const expression = (sid, name) => json(`${face(sid)}/expression/${named(name)}`);
export const saveExpression = (sid, name, vertices, gaze = null) => json(`${face(sid)}/expression/${named(name)}`, jsonBody({ vertices, gaze }));
export const articulate = (sid, name, params, gaze = null) => json(`${face(sid)}/expression/${named(name)}/mouth`, jsonBody({ params, gaze }));
export const look = (sid, name, [x, y]) => json(`${face(sid)}/expression/${named(name)}/gaze`, jsonBody({ x, y }));
export const forgetExpression = (sid, name) => json(`${face(sid)}/expression/${named(name)}`, { method: "DELETE" });
export const poolFile = (sid) => blob(`${face(sid)}/pool.json`);

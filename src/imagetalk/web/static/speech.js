// Speak: one utterance at a time, streamed from /speak part by part, its sound played back to back
// (audio.js) and its pose taken from the sound's clock; plus the latency marks the page shows.

import { speak, speakRecording } from "./api.js";
import { Track, wavSamples } from "./audio.js";
import { speakBody } from "./prepare.js";
import { decodeStream, emptyStream, fromBase64, placeFrames, readLines, sample } from "./stream.js";
import { $, clearError, errorShown, fail, lifeSettings, say, voiceName } from "./ui.js";

// One utterance: its growing vertex stream, its sound (`track`), where it is, and its latency marks
// (milliseconds from the click).
class Utterance {
  constructor(started, ctx, out) {
    this.started = started; this.track = new Track(ctx, out);
    this.active = true; // not stopped or finished
    this.playing = false; // its sound is heard
    this.done = false; // all its parts are in
    this.duration = null; this.time = 0; this.key = null; this.voice = null; this.soundS = 0;
    this.stream = emptyStream();
    this.parts = []; this.marks = {}; this.lipsAtStart = null;
    this.controller = new AbortController();
  }

  get ctx() { return this.track.ctx; }
  get segments() { return this.track.segments; }
  get sources() { return this.track.sources; }
  get late() { return this.track.late; }
}

export class Speaker {
  // `sound`: the page's Sound; `motion`: the face's Motion (for the fades); `mouth`: the Mouth (for the lips'
  // mark); `lastDrawn()`: the positions last drawn; `onSpeak()`: Speak pressed; `onDone(utt)`: all parts in;
  // `onRecording({ match, heard })`: a recording's syllables were found (`heard`: the words recognised, or null).
  constructor({ sound, motion, mouth, lastDrawn, onSpeak, onDone, onRecording }) {
    Object.assign(this, { sound, motion, mouth, lastDrawn, onSpeak, onDone, onRecording });
    this.recording = null; // the last recording spoken (a File)
    this.sid = null;
    this.utt = null; // the utterance last started
    this.speaking = false; // its sound is being heard and the face follows it
    this.speech = null; // its stream, once heard
    this.lastUtt = null; // the server's key of the last complete utterance (for Download video)
    this.timing = null;
  }

  // A new face: what was said stops.
  setFace(sid) {
    this.stop(this.utt, performance.now());
    this.sid = sid; this.utt = null; this.speech = null; this.speaking = false;
  }

  // An utterance is under way (its sound may still be playing).
  active() { return Boolean(this.utt && this.utt.active); }

  // The voice is still making the utterance.
  making() { return Boolean(this.utt && this.utt.active && !this.utt.done); }

  // Between Speak and the first sound.
  waiting() { return Boolean(this.utt && this.utt.active && !this.utt.playing); }

  // What the face follows now: { stream, time } while speaking, else null.
  pose() {
    const u = this.utt;
    return this.speaking && u && u.stream.frames ? u : null;
  }

  stop(u, now) {
    if (!u) return;
    if (u.active && this.speaking) { this.motion.startFade(now); this.speaking = false; }
    u.active = false;
    u.controller.abort();
    u.track.stop();
  }

  // Speak `text` (by default the text box's) in the chosen voice.
  async speak(text = $("text").value) {
    if (!this.sid) { fail("choose a face image first"); return; }
    if (!text || !text.trim()) { fail("type some Chinese text first"); return; }
    await this.run((signal) => speak(this.sid, speakBody(text), signal), "speaking…");
  }

  // The user's own recording (a File), its transcript `text` ("": the server recognises it first). It is
  // streamed as a text is, so everything after the request is the same utterance.
  async speakRecording(file, text) {
    if (!this.sid) { fail("choose a face image first"); return; }
    this.recording = file; // kept, to be sent again with a corrected transcript
    await this.run((signal) => speakRecording(this.sid, file, { ...lifeSettings(), text }, signal),
      `finding the syllables in ${file.name}${text.trim() ? "" : " (hearing it first)"}…`);
  }

  // One utterance: `request(signal)` resolves to the streamed Response; `waiting` is shown if it is slow.
  async run(request, waiting) {
    clearError();
    const started = performance.now();
    this.stop(this.utt, started); // Speak while speaking starts afresh
    const ctx = this.sound.open(voiceName(), this.active()); // while the key press or click still counts as the user's gesture
    const u = new Utterance(started, ctx, this.sound.out);
    u.lipsAtStart = this.mouth.lipsOf(this.lastDrawn()); // the lips as last drawn, at the click, for the latency mark
    this.utt = u; this.timing = u.marks;
    // Nothing on the page changes at the click: without a GPU every repaint holds up the next frames, and the
    // first sound follows in about a tenth of a second. Only a slow answer is announced.
    setTimeout(() => { if (this.utt === u && !u.playing && u.active) say(waiting); }, 250);
    try {
      this.onSpeak();
      const response = await request(u.controller.signal);
      u.marks.response = Math.round(performance.now() - started);
      await readLines(response, (message) => this.onMessage(u, message));
      if (u.active && !u.done) throw new Error("the speech stopped before its end; press Speak again");
    } catch (error) {
      if (u.controller.signal.aborted && this.utt !== u) return; // interrupted by a new Speak
      if (!errorShown()) fail(error.message); // (an HTTP error is shown already)
      this.stop(u, performance.now());
      say("");
    }
  }

  async onMessage(u, message) {
    if (!u.active) return;
    if (message.type === "error") throw new Error(message.error);
    if (message.type === "frames") { // the rest of the first part's frames
      if (message.stream) placeFrames(u.stream, await decodeStream(message.stream), message.from_frame);
      return;
    }
    if (message.type !== "part") return;
    const arrived = Math.round(performance.now() - u.started);
    if (message.stream) placeFrames(u.stream, await decodeStream(message.stream), message.from_frame);
    const pcm = wavSamples(fromBase64(message.audio));
    if (!u.active) return;
    u.track.schedule(message, pcm);
    if (message.index === 0) u.marks.scheduled = Math.round(performance.now() - u.started);
    u.parts.push({ index: message.index, arrived, server: message.server_ms, voice: message.voice_ms,
      fromFrame: message.from_frame, frames: message.frames, startSample: message.start_sample,
      samples: message.samples, streamBytes: message.stream ? Math.floor(message.stream.length * 3 / 4) : 0 });
    if (message.index === 0) {
      u.key = message.utt; u.voice = message.voice; u.marks.firstPart = arrived; u.marks.server = message.server_ms;
      u.soundS = message.sound_s; u.marks.prepared = Boolean(message.prepared);
      if (message.recording) this.onRecording(message.recording);
      else this.sound.learnRate(voiceName(), message.sample_rate); // a recording's rate is not the voice's
    }
    if (message.last) {
      u.done = true; u.duration = (message.start_sample + message.samples) / message.sample_rate;
      u.stream.duration = u.duration; u.marks.lastPart = arrived;
      this.lastUtt = message.utt;
      showProgress(u);
      this.onDone(u); // for Speak pressed again
    }
  }

  // Each frame, before drawing: the utterance's time from the sound heard now, and the switches between
  // idle and speech when its sound starts and ends.
  follow(now) {
    const u = this.utt;
    if (!u || !u.active || !u.track.started) return;
    const heard = u.track.heard(now), t = u.track.timeAt(heard);
    if (t === null) return;
    u.time = t;
    if (!u.playing) {
      u.playing = true; this.speaking = true; this.speech = u.stream;
      this.motion.startFade(now, u.stream.frames ? sample(u.stream, 0, new Float32Array(u.stream.n)) : null);
      u.marks.motion = Math.round(now - u.started);
      u.marks.audio = Math.round(now - (heard - u.segments[0].when) * 1000 - u.started);
      u.marks.sound = u.marks.audio + Math.round(1000 * u.soundS); // the first syllable's onset, heard
      setTimeout(() => showProgress(u), 250); // not in the first frames of speech (see speak)
    }
    if (u.done && t >= u.duration - 1e-6) { u.active = false; this.speaking = false; this.motion.startFade(now); }
  }

  // Each frame drawn, for the latency figures: when the drawn lips first move away from where they were at Speak.
  noteMouth(now, pos) {
    const u = this.utt;
    if (!u || u.marks.mouth !== undefined) return;
    if (!u.lipsAtStart) { u.lipsAtStart = this.mouth.lipsOf(pos); return; }
    if (!u.playing) return;
    if (this.mouth.moved(pos, u.lipsAtStart)) { u.marks.mouth = Math.round(now - u.started); setTimeout(() => showProgress(u), 250); }
  }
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

// Sound: the parts of an utterance back to back with Web Audio, and the clock the lips follow.
//
// The server streams an utterance part by part (see docs/web.md): each part's WAV becomes an AudioBuffer
// started on the one AudioContext timeline exactly where the previous part ends, so the parts play as one
// sound. The pose is taken from that clock: the time heard now, mapped back to the utterance's time.

const START_AHEAD_S = 0.012; // a part is started this far ahead, so its start time is exact
// The smallest output buffer the browser allows: Chromium gives "interactive" 10 ms of buffer and 32 ms of
// output latency, 0 gives 5 ms and 16 ms (measured headless), and the first sound comes that much sooner.
// The graph is a few buffer sources into one gain, so so small a buffer costs the audio thread nothing.
const LATENCY_HINT = 0;

// The page's sound output: one AudioContext and the gain every part plays through (`ctx`, `out`).
export class Sound {
  constructor(sampleRates = {}) {
    this.ctx = null; this.out = null;
    this.rates = { ...sampleRates }; // each voice's sample rate, as far as known
  }

  rateOf(voice) { return this.rates[voice]; }

  learnRate(voice, rate) { this.rates[voice] = rate; }

  // One context at the voice's sample rate: the buffers play unresampled and every part starts on a whole
  // sample. (The page's first context takes about 0.1 s to open, so it is opened before Speak is pressed.)
  // `busy`: an utterance is playing on the context now, so it is kept even at another rate.
  open(voice, busy) {
    const rate = this.rateOf(voice);
    if (this.ctx && rate && this.ctx.sampleRate !== rate && !busy) { this.ctx.close().catch(() => {}); this.ctx = null; }
    if (!this.ctx) {
      const Context = window.AudioContext || window.webkitAudioContext;
      try { this.ctx = new Context(rate ? { sampleRate: rate, latencyHint: LATENCY_HINT } : { latencyHint: LATENCY_HINT }); }
      catch (_) { this.ctx = new Context({ latencyHint: LATENCY_HINT }); } // a rate this browser refuses
      this.out = this.ctx.createGain();
      this.out.connect(this.ctx.destination);
    }
    if (this.ctx.state === "suspended") this.ctx.resume().catch(() => {});
    return this.ctx;
  }
}

// The context time being heard at performance time `now` (the output's latency taken off).
export function heardTime(ctx, now) {
  const stamp = ctx.getOutputTimestamp ? ctx.getOutputTimestamp() : null;
  if (stamp && stamp.performanceTime > 0) {
    return stamp.contextTime + Math.max(-0.1, Math.min(0.1, (now - stamp.performanceTime) / 1000));
  }
  return ctx.currentTime - (ctx.outputLatency || ctx.baseLatency || 0);
}

// 16-bit mono PCM WAV (as imagetalk/web/codec.py writes it) to samples.
export function wavSamples(bytes) {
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

// One utterance's sound: its parts scheduled back to back on `ctx`, into `out`.
export class Track {
  constructor(ctx, out) {
    this.ctx = ctx; this.out = out;
    this.segments = []; // per part: when it starts on the context, its offset in the utterance, …
    this.sources = [];
    this.late = 0; // parts that came too late to join on
  }

  // `part`: { index, start_sample } as the server sends it; `pcm`: { rate, samples }.
  schedule(part, pcm) {
    const ctx = this.ctx, rate = pcm.rate;
    const buffer = ctx.createBuffer(1, Math.max(1, pcm.samples.length), rate);
    buffer.copyToChannel(pcm.samples, 0);
    const previous = this.segments[this.segments.length - 1];
    // A contiguous run: each part starts where the run's first part started plus the samples before it, on a
    // whole sample of the context (a start between two samples would play the part interpolated).
    const frameAt = (seconds) => Math.ceil(seconds * ctx.sampleRate - 1e-6);
    let runFrame = previous ? previous.runFrame : frameAt(ctx.currentTime + START_AHEAD_S);
    let runSample = previous ? previous.runSample : part.start_sample;
    let startFrame = runFrame + Math.round((part.start_sample - runSample) * ctx.sampleRate / rate);
    if (startFrame < frameAt(ctx.currentTime + 0.002)) { // too late to join on: a gap in the sound, the lips wait
      startFrame = runFrame = frameAt(ctx.currentTime + START_AHEAD_S); runSample = part.start_sample; this.late++;
    }
    const when = startFrame / ctx.sampleRate;
    const source = ctx.createBufferSource();
    source.buffer = buffer;
    source.connect(this.out);
    source.start(when);
    const segment = { index: part.index, when, ahead: when - ctx.currentTime, offset: part.start_sample / rate,
      duration: pcm.samples.length / rate, samples: pcm.samples.length, runFrame, runSample, ended: null };
    source.onended = () => { segment.ended = ctx.currentTime; };
    this.segments.push(segment); this.sources.push(source);
  }

  get started() { return this.segments.length > 0; }

  // The context time heard at performance time `now`.
  heard(now) { return heardTime(this.ctx, now); }

  // The utterance's time for the sound heard at context time `heard`: inside a part, its offset plus the time
  // since it started; in a gap (a late part), the end of the part before. Null before the first part is heard.
  timeAt(heard) {
    for (let k = this.segments.length - 1; k >= 0; k--) {
      const seg = this.segments[k];
      if (seg.when <= heard) return seg.offset + Math.min(heard - seg.when, seg.duration);
    }
    return null;
  }

  stop() {
    for (const source of this.sources) { try { source.stop(); } catch (_) { /* not started */ } }
  }
}

// The first part made while the text is typed (POST /speak/prepare), so that Speak answers at once.
//
// It is made as soon as the typing pauses (and again after each utterance, for Speak pressed again). The
// server keeps it for a request with exactly the same body, on the same face; anything else is made
// afresh. A keystroke waits for the next one; a paste or an input method's commit (many characters at
// once) is prepared at once. One request at a time: a change meanwhile is prepared when it is done.

import { prepareSpeech } from "./api.js";
import { switches } from "./debug.js";
import { lifeSettings } from "./ui.js";

export const PREPARE_AFTER_MS = 120;

// The body Speak sends to /speak; a prepared first part is used for exactly this body.
export function speakBody(text) {
  const { whole, prepare } = switches();
  return { ...lifeSettings(), text, whole, fresh: !prepare };
}

export class Preparer {
  // `text()`: the text as typed now; `busy()`: the voice is making an utterance now; `maxText`: the longest text.
  constructor({ text, busy, maxText }) {
    this.text = text; this.busy = busy; this.maxText = maxText;
    this.sid = null;
    this.key = null; // the body of the first part the server is making or has made
    this.prepared = null; // that body once the server has it made
    this.timer = 0; this.preparing = false; this.again = false;
  }

  setFace(sid) { this.sid = sid; }

  schedule(delay = PREPARE_AFTER_MS) {
    clearTimeout(this.timer);
    if (switches().prepare) this.timer = setTimeout(() => this.now().catch(() => {}), delay);
  }

  // The face or a setting changed: what was made no longer fits.
  invalidate() { this.key = null; }

  // Speak was pressed: what was made is used now, or not at all.
  cancel() { clearTimeout(this.timer); this.key = null; this.prepared = null; }

  async now() {
    if (this.preparing) { this.again = true; return; }
    const text = this.text();
    if (!switches().prepare || !this.sid || !text.trim() || text.length > this.maxText) return;
    if (this.busy()) { this.schedule(); return; } // the voice is busy
    const key = JSON.stringify(speakBody(text));
    if (key === this.key) return;
    this.key = key; this.prepared = null; this.preparing = true;
    try {
      const ok = await prepareSpeech(this.sid, key);
      if (this.key === key) { if (ok) this.prepared = key; else this.key = null; }
    } finally {
      this.preparing = false;
      if (this.again) { this.again = false; this.schedule(0); }
    }
  }
}

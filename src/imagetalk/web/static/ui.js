// The page's few shared DOM helpers: the status line, the error line, downloads, and the settings form.

export const $ = (id) => document.getElementById(id);

export function say(text) { $("status").textContent = text; }

export function fail(text) { const e = $("error"); e.textContent = text; e.hidden = false; }

export function clearError() { if (!$("error").hidden) { $("error").hidden = true; $("error").textContent = ""; } }

export const errorShown = () => !$("error").hidden;

export function download(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url; a.download = name; document.body.appendChild(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

export const voiceName = () => $("voice").value;

// The switches that shape an utterance or the idle loop (the server's `Life`).
export function lifeSettings() {
  return {
    voice: $("voice").value, rate: +$("rate").value, emotion: $("emotion").value, strength: +$("strength").value,
    coarticulation: $("coarticulation").value, blink: $("blink").checked, head: +$("head").value,
    jitter: +$("jitter").value,
  };
}

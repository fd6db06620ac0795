// The faces found in a group photo, numbered as `imagetalk faces` and `say --face N` number them (largest
// first, equal sizes left to right): a box over each, and a click on one fits the mask to that face.

import * as api from "./api.js";
import { $, say } from "./ui.js";

// `face`: { sid, scale } of the face shown; `faces`: the upload's [{ index, box, score }];
// `onChosen(mask)`: the new mask, once the server has fitted it. Nothing is shown for one face or none.
export function showFaces(face, faces, onChosen) {
  const stage = $("stage");
  for (const old of stage.querySelectorAll(".face-choice")) old.remove();
  if (!faces || faces.length < 2) return;
  const buttons = faces.map(({ index, box }) => {
    const [x, y, w, h] = box.map((v) => v * face.scale);
    const button = document.createElement("button");
    Object.assign(button, { type: "button", className: "face-choice", textContent: String(index),
      title: `make face ${index} talk` });
    Object.assign(button.style, { left: `${x}px`, top: `${y}px`, width: `${w}px`, height: `${h}px` });
    button.dataset.index = String(index);
    button.addEventListener("click", async () => {
      say(`fitting the mask to face ${index}…`);
      let mask;
      try { mask = await api.chooseFace(face.sid, index); } catch (_) { say(""); return; }
      for (const other of buttons) other.classList.toggle("chosen", other === button);
      onChosen(mask);
      say(`mask fitted to face ${index}`);
    });
    stage.append(button);
    return button;
  });
  buttons[0].classList.add("chosen");
  say(`${faces.length} faces found; the mask is on face 0, the largest: click another face to make it talk`);
}

// Marks of earlier decisions drawn over the frame at their projection (session pixels, like the lens outline), each
// with its number, label and screener, and each a target: a click opens the lens on it.
import { projectToScreen } from "./vec3.js";

const SVG_NS = "http://www.w3.org/2000/svg";
// The ring's radius on screen; the click target is the ring and its text.
const RING_RADIUS_PX = 11;

// The text beside a mark: "L1-2 knife · sam".
export function earlierMarkText(mark) {
  return `L${mark.level}-${mark.number}${mark.label ? ` ${mark.label}` : ""} · ${mark.user}`;
}

// Draws `marks` ({ pointMm, label, user, level, number }) into `svg` for the camera `frame` (vec3.js cameraFrame);
// onOpen(index) runs on a click on one. Marks behind the eye are left out.
export function drawEarlierMarks(svg, frame, marks, onOpen) {
  marks.forEach((mark, index) => {
    const px = projectToScreen(frame, mark.pointMm);
    if (!px) return;
    const group = document.createElementNS(SVG_NS, "g");
    group.setAttribute("class", "earlier-mark");
    group.dataset.index = String(index);
    group.dataset.px = `${px[0].toFixed(1)},${px[1].toFixed(1)}`;
    const title = document.createElementNS(SVG_NS, "title");
    title.textContent = `${earlierMarkText(mark)}: click to open the lens here`;
    const ring = document.createElementNS(SVG_NS, "circle");
    ring.setAttribute("cx", px[0].toFixed(2));
    ring.setAttribute("cy", px[1].toFixed(2));
    ring.setAttribute("r", String(RING_RADIUS_PX));
    const text = document.createElementNS(SVG_NS, "text");
    text.setAttribute("x", (px[0] + RING_RADIUS_PX + 3).toFixed(2));
    text.setAttribute("y", (px[1] - RING_RADIUS_PX).toFixed(2));
    text.textContent = earlierMarkText(mark);
    group.append(title, ring, text);
    // The stage under the overlay orbits on a drag and opens the lens on a double-click: a press on a mark is the
    // mark's alone, but for shift, which goes on to the stage (shift + double-click places a mark there too).
    for (const type of ["pointerdown", "dblclick"]) {
      group.addEventListener(type, (event) => {
        if (event.shiftKey) return;
        event.stopPropagation();
        event.preventDefault();
      });
    }
    group.addEventListener("click", (event) => {
      if (event.shiftKey) return;
      event.stopPropagation();
      onOpen(index);
    });
    svg.append(group);
  });
}

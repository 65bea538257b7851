// Drawings for prompts: the block on the head for a mounting (M1/M2/M3), and a dial for a turn.
import { s } from "./dom";

/** Per mounting: the block axis along the shaft, the one up at phi = 0, and the third one. */
const MOUNTINGS: Record<string, { along: string; up: string; across: string; out: boolean }> = {
  // Right-handed: along x up = toward the viewer (shaft to the right, up up, out of the page).
  // M1: Y along, Z up -> X = Y x Z = shaft x up: toward the viewer.
  M1: { along: "Y", up: "Z", across: "X", out: true },
  // M2: Z along, Y up -> X = Y x Z = up x shaft: away from the viewer.
  M2: { along: "Z", up: "Y", across: "X", out: false },
  // M3: X along, Z up -> Y = Z x X = up x shaft: away from the viewer.
  M3: { along: "X", up: "Z", across: "Y", out: false },
};

export function mountingCaption(m: string): string {
  const d = MOUNTINGS[m];
  return d ? `${m}: ${d.along} along the shaft, ${d.up} up` : `${m || "?"}: unknown mounting`;
}

function arrow(x1: number, y1: number, x2: number, y2: number, cls: string, label: string, lx: number, ly: number): SVGElement {
  return s(
    "g",
    { class: cls },
    s("line", { x1, y1, x2, y2, "marker-end": "url(#arrowhead)" }),
    s("text", { x: lx, y: ly }, label),
  );
}

/** Side view: the head (disc, horizontal shaft), the block on its face with its axes X, Y, Z. */
export function mountingDrawing(mounting: string): SVGElement {
  const d = MOUNTINGS[mounting];
  const svg = s("svg", {
    viewBox: "0 0 360 250",
    testid: "mounting-drawing",
    "data-mounting": mounting,
    class: "drawing",
    role: "img",
    "aria-label": mountingCaption(mounting),
  });
  svg.appendChild(
    s("defs", null,
      s("marker", { id: "arrowhead", viewBox: "0 0 10 10", refX: 9, refY: 5, markerWidth: 7, markerHeight: 7, orient: "auto-start-reverse" },
        s("path", { d: "M0,0 L10,5 L0,10 z", class: "arrowhead" }))),
  );
  svg.appendChild(s("title", null, mountingCaption(mounting)));
  // Stand and shaft (horizontal, pointing right).
  svg.appendChild(s("rect", { x: 14, y: 112, width: 40, height: 110, class: "stand" }));
  svg.appendChild(arrow(30, 150, 340, 150, "shaft", "shaft", 300, 143));
  // The head: a disc seen from the side, its face toward the block.
  svg.appendChild(s("ellipse", { cx: 96, cy: 150, rx: 16, ry: 78, class: "disc" }));
  svg.appendChild(s("path", { d: "M 70 82 A 30 80 0 0 0 70 218", class: "phi-arc", "marker-end": "url(#arrowhead)" }));
  svg.appendChild(s("text", { x: 58, y: 76, class: "phi-label" }, "phi"));
  // The block on the face (an oblique box).
  const bx = 112, by = 104, bw = 70, bh = 60, dx = 16, dy = -12;
  svg.appendChild(s("path", { d: `M${bx},${by} l${dx},${dy} h${bw} v${bh} l${-dx},${-dy} z`, class: "block-back" }));
  svg.appendChild(s("rect", { x: bx, y: by, width: bw, height: bh, class: "block" }));
  svg.appendChild(s("text", { x: bx + 6, y: by + bh - 6, class: "block-label" }, "block"));
  if (d) {
    const cx = bx + bw / 2, cy = by + bh / 2;
    svg.appendChild(arrow(cx, cy, cx + 92, cy, "axis axis-along", d.along, cx + 96, cy - 6));
    svg.appendChild(arrow(cx, cy, cx, cy - 86, "axis axis-up", d.up, cx + 6, cy - 78));
    if (d.out) {
      svg.appendChild(arrow(cx, cy, cx - 52, cy + 62, "axis axis-across", `${d.across} (toward you)`, cx - 34, cy + 80));
    } else {
      svg.appendChild(arrow(cx, cy, cx + 44, cy - 44, "axis axis-across", `${d.across} (away from you)`, cx + 40, cy - 52));
    }
  }
  svg.appendChild(s("text", { x: 180, y: 244, class: "caption" }, mountingCaption(mounting)));
  return svg;
}

/** A dial with the target angle marked, for a manual turn of the head. */
export function turnDial(targetDeg: number): SVGElement {
  const svg = s("svg", { viewBox: "0 0 220 230", testid: "turn-drawing", "data-target-deg": String(targetDeg), class: "drawing dial-drawing", role: "img" });
  const cx = 110, cy = 110, r = 90;
  svg.appendChild(s("circle", { cx, cy, r, class: "dial" }));
  for (let a = 0; a < 360; a += 30) {
    const t = (a * Math.PI) / 180;
    const x1 = cx + Math.sin(t) * (r - 10), y1 = cy - Math.cos(t) * (r - 10);
    const x2 = cx + Math.sin(t) * r, y2 = cy - Math.cos(t) * r;
    svg.appendChild(s("line", { x1, y1, x2, y2, class: "dial-tick" }));
    if (a % 90 === 0) svg.appendChild(s("text", { x: cx + Math.sin(t) * (r - 24), y: cy - Math.cos(t) * (r - 24) + 4, class: "dial-label" }, `${a}°`));
  }
  const t = (targetDeg * Math.PI) / 180;
  svg.appendChild(s("line", { x1: cx, y1: cy, x2: cx + Math.sin(t) * (r - 14), y2: cy - Math.cos(t) * (r - 14), class: "dial-needle" }));
  svg.appendChild(s("circle", { cx, cy, r: 5, class: "dial-hub" }));
  svg.appendChild(s("text", { x: cx, y: 224, class: "caption" }, `turn the head to ${targetDeg}°`));
  return svg;
}

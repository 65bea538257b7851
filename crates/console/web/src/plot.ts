// A small SVG plot: axes with nice ticks, several series (lines, steps, points), error bars, markers, titles.
import { s } from "./dom";

export interface Point {
  x: number;
  y: number;
  /** Half-length of an error bar (same unit as y). */
  err?: number;
  /** Hover/tap text. */
  title?: string;
  /** Drawn as a red marker. */
  mark?: boolean;
}

export interface Series {
  name: string;
  cls: string;
  points: Point[];
  line?: boolean;
  step?: boolean;
  dots?: boolean;
  dashed?: boolean;
}

export interface VLine {
  x: number;
  title: string;
  cls?: string;
}

export interface PlotOptions {
  xLabel: string;
  yLabel: string;
  title?: string;
  width?: number;
  height?: number;
  xDomain?: [number, number];
  yDomain?: [number, number];
  xFormat?: (v: number) => string;
  xTicks?: { x: number; label: string }[];
  vlines?: VLine[];
  empty?: string;
}

/** 1, 2 or 5 times a power of ten near `span / n`. */
export function niceStep(span: number, n: number): number {
  if (!(span > 0) || !Number.isFinite(span)) return 1;
  const raw = span / n;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const f = raw / p;
  return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * p;
}

export function niceTicks(lo: number, hi: number, n = 5): { ticks: number[]; step: number } {
  const step = niceStep(hi - lo, n);
  const ticks: number[] = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
    ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    if (ticks.length > 50) break;
  }
  return { ticks, step };
}

const SUPERSCRIPT: Record<string, string> = { "-": "⁻", "0": "⁰", "1": "¹", "2": "²", "3": "³", "4": "⁴", "5": "⁵", "6": "⁶", "7": "⁷", "8": "⁸", "9": "⁹" };

/**
 * A tick label as a person writes it, with just the digits its step needs: "0.25", "1200";
 * beyond five decimals or 10⁷, a mantissa times a power of ten ("2×10⁻⁷", "-1.5×10⁻⁶"), and
 * zero as "0".
 */
export function tickLabel(v: number, step: number): string {
  const dec = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  if (dec <= 5 && Math.abs(v) < 1e7) return v.toFixed(dec);
  if (v === 0) return "0";
  const exponent = Math.floor(Math.log10(Math.abs(v)) + 1e-9);
  const digits = Math.max(0, Math.min(6, exponent - Math.floor(Math.log10(step) + 1e-9)));
  const mantissa = (v / Math.pow(10, exponent)).toFixed(digits).replace(/\.?0+$/, "");
  const power = String(exponent).replace(/[-0-9]/g, (c) => SUPERSCRIPT[c]);
  return mantissa === "1" ? `10${power}` : mantissa === "-1" ? `-10${power}` : `${mantissa}×10${power}`;
}

function extent(vals: number[], pad: number): [number, number] {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of vals) {
    if (!Number.isFinite(v)) continue;
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) {
    const d = Math.abs(lo) * 1e-3 || 1e-6;
    return [lo - d, hi + d];
  }
  const d = (hi - lo) * pad;
  return [lo - d, hi + d];
}

/** Draws the plot into `svg` (replacing what it held); `svg` keeps its own attributes. */
export function drawPlot(svg: SVGElement, opt: PlotOptions, series: Series[]): void {
  const W = opt.width ?? 640;
  const H = opt.height ?? 260;
  const L = 74;
  const R = 12;
  // The title, then (with several series) the legend's strip, then the frame: nothing on the data.
  const legendH = series.length > 1 ? 18 : 0;
  const T = (opt.title ? 22 : 10) + legendH;
  const B = 40;
  svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
  svg.setAttribute("role", "img");
  svg.classList.add("plot");
  svg.replaceChildren();
  if (opt.title) svg.appendChild(s("text", { x: L, y: 15, class: "plot-title" }, opt.title));

  const pts = series.flatMap((se) => se.points);
  const xs = pts.map((p) => p.x).concat((opt.vlines ?? []).map((v) => v.x));
  const ys = pts.flatMap((p) => (p.err && Number.isFinite(p.err) ? [p.y - p.err, p.y + p.err] : [p.y]));
  const [x0, x1] = opt.xDomain ?? extent(xs, 0.02);
  const [y0, y1] = opt.yDomain ?? extent(ys, 0.06);
  const px = (x: number) => L + ((x - x0) / (x1 - x0 || 1)) * (W - L - R);
  const py = (y: number) => H - B - ((y - y0) / (y1 - y0 || 1)) * (H - T - B);

  const axes = s("g", { class: "axes" });
  axes.appendChild(s("rect", { x: L, y: T, width: W - L - R, height: H - T - B, class: "frame" }));
  const yt = niceTicks(y0, y1, 5);
  for (const v of yt.ticks) {
    const y = py(v);
    axes.appendChild(s("line", { x1: L, x2: W - R, y1: y, y2: y, class: "grid" }));
    axes.appendChild(s("text", { x: L - 5, y: y + 4, class: "tick tick-y" }, tickLabel(v, yt.step)));
  }
  const xticks = opt.xTicks ?? (() => {
    const t = niceTicks(x0, x1, 6);
    return t.ticks.map((x) => ({ x, label: opt.xFormat ? opt.xFormat(x) : tickLabel(x, t.step) }));
  })();
  for (const t of xticks) {
    const x = px(t.x);
    if (x < L - 0.5 || x > W - R + 0.5) continue;
    axes.appendChild(s("line", { x1: x, x2: x, y1: T, y2: H - B, class: "grid" }));
    axes.appendChild(s("text", { x, y: H - B + 15, class: "tick tick-x" }, t.label));
  }
  axes.appendChild(s("text", { x: (L + W - R) / 2, y: H - 6, class: "axis-label" }, opt.xLabel));
  axes.appendChild(
    s("text", { x: 12, y: (T + H - B) / 2, class: "axis-label", transform: `rotate(-90 12 ${(T + H - B) / 2})` }, opt.yLabel),
  );
  svg.appendChild(axes);

  if (pts.length === 0 && opt.empty) {
    svg.appendChild(s("text", { x: (L + W - R) / 2, y: (T + H - B) / 2, class: "plot-empty" }, opt.empty));
  }

  for (const v of opt.vlines ?? []) {
    const x = px(v.x);
    svg.appendChild(
      s("line", { x1: x, x2: x, y1: T, y2: H - B, class: ["vline", v.cls] }, s("title", null, v.title)),
    );
  }

  for (const se of series) {
    const g = s("g", { class: ["series", se.cls], "data-series": se.name });
    const ok = se.points.filter((p) => Number.isFinite(p.x) && Number.isFinite(p.y));
    if (se.line !== false && ok.length > 1) {
      let coords: string[];
      if (se.step) {
        coords = [];
        ok.forEach((p, i) => {
          if (i > 0) coords.push(`${px(p.x).toFixed(1)},${py(ok[i - 1].y).toFixed(1)}`);
          coords.push(`${px(p.x).toFixed(1)},${py(p.y).toFixed(1)}`);
        });
      } else {
        coords = ok.map((p) => `${px(p.x).toFixed(1)},${py(p.y).toFixed(1)}`);
      }
      g.appendChild(s("polyline", { points: coords.join(" "), class: ["line", se.dashed && "dashed"] }, s("title", null, se.name)));
    }
    for (const p of ok) {
      const cx = px(p.x);
      const cy = py(p.y);
      if (p.err && Number.isFinite(p.err)) {
        const a = py(p.y - p.err);
        const b = py(p.y + p.err);
        g.appendChild(s("line", { x1: cx, x2: cx, y1: a, y2: b, class: "errbar" }));
        g.appendChild(s("line", { x1: cx - 4, x2: cx + 4, y1: a, y2: a, class: "errbar" }));
        g.appendChild(s("line", { x1: cx - 4, x2: cx + 4, y1: b, y2: b, class: "errbar" }));
      }
      if (se.dots || p.mark) {
        g.appendChild(
          s("circle", { cx, cy, r: p.mark ? 5 : 3, class: p.mark ? "mark" : "dot" }, s("title", null, p.title ?? `${se.name}: ${p.y}`)),
        );
      }
    }
    svg.appendChild(g);
  }

  if (series.length > 1) {
    const legend = s("g", { class: "legend" });
    let x = L;
    const y = T - legendH + 4;
    for (const se of series) {
      legend.appendChild(s("line", { x1: x, x2: x + 16, y1: y, y2: y, class: ["series", se.cls, "legend-line", se.dashed && "dashed"] }));
      legend.appendChild(s("text", { x: x + 20, y: y + 4, class: "legend-text" }, se.name));
      x += 28 + se.name.length * 7;
    }
    svg.appendChild(legend);
  }
}

/** A new plot element with `attrs` (e.g. data-testid). */
export function plotElement(attrs: Record<string, unknown>): SVGElement {
  return s("svg", { ...attrs, class: "plot", preserveAspectRatio: "xMidYMid meet" });
}

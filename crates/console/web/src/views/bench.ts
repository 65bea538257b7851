// Bench view: the instruments and data disk from getBench, live angle/voltages/chamber and a 60 s plot.
import type { BenchInfo, BenchSample } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { watchBench } from "../benchstream";
import { fill, h, perFrame, setText } from "../dom";
import { DASH, fixed, megabytes } from "../format";
import { drawPlot, plotElement, type Series } from "../plot";
import type { Route } from "../router";

const WINDOW_S = 60;

function instrumentsTable(info: BenchInfo): HTMLTableElement {
  return h(
    "table",
    { testid: "bench-instruments", class: "grid-table" },
    h("thead", null, h("tr", null, ...["role", "kind", "port", "identity", "connected", "last error"].map((t) => h("th", null, t)))),
    h(
      "tbody",
      null,
      info.instruments.map((i) =>
        h(
          "tr",
          { "data-role": i.role, class: i.connected ? "ok" : "bad" },
          h("td", null, i.role),
          h("td", null, i.kind),
          h("td", null, i.port),
          h("td", { class: "mono" }, i.identity || DASH),
          h("td", { class: i.connected ? "yes" : "no" }, i.connected ? "yes" : "no"),
          h("td", { class: "last-error" }, i.lastError),
        ),
      ),
    ),
  );
}

export function benchView(root: HTMLElement, _route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "bench-error", role: "alert" });
  const sampleError = h("p", { class: "warn", testid: "bench-sample-error" });
  const summary = h("dl", { class: "facts", testid: "bench-summary" });
  const instruments = h("div", { class: "table-wrap" });
  const angle = h("span", { testid: "bench-angle", class: "big mono" }, DASH);
  const voltages = h("span", { testid: "bench-voltages", class: "big mono" }, DASH);
  const chamber = h("span", { testid: "bench-chamber", class: "mono" }, DASH);
  const plot = plotElement({ testid: "bench-plot" });
  root.append(
    h("h1", null, "Bench"),
    error,
    h(
      "section",
      { class: "card live" },
      h("h2", null, "Live"),
      h("div", { class: "live-row" }, h("span", { class: "label" }, "angle (°)"), angle),
      h("div", { class: "live-row" }, h("span", { class: "label" }, "voltages x, y, z (V)"), voltages),
      h("div", { class: "live-row" }, h("span", { class: "label" }, "chamber (°C)"), chamber),
      sampleError,
      plot,
    ),
    h("section", { class: "card" }, h("h2", null, "Instruments"), instruments, summary),
  );

  const load = () =>
    client.getBench({}, { signal }).then(
      (info) => {
        setText(error, "");
        fill(instruments, instrumentsTable(info));
        const free = info.dataDiskFreeBytes, total = info.dataDiskTotalBytes;
        fill(
          summary,
          h("dt", null, "stand"), h("dd", null, info.standKind),
          h("dt", null, "daemon"), h("dd", null, info.daemonVersion),
          h("dt", null, "g (m/s²)"), h("dd", { testid: "bench-g", class: "mono" }, fixed(info.gMps2, 6)),
          h("dt", null, "data dir"), h("dd", { testid: "bench-data-dir", class: "mono" }, info.dataDir || DASH),
          h("dt", null, "disk free / total"), h("dd", { testid: "bench-disk" }, `${megabytes(free)} / ${megabytes(total)}`),
          h("dt", null, "active run"),
          h("dd", null, info.activeRunId ? h("a", { href: `#/run/${encodeURIComponent(info.activeRunId)}`, testid: "bench-active-run" }, info.activeRunId) : "none"),
        );
      },
      (e) => {
        if (!isAbort(e, signal)) setText(error, errorText(e));
      },
    );
  load();
  const timer = setInterval(load, 5000);
  signal.addEventListener("abort", () => clearInterval(timer));

  const samples: { t: number; u: number[] }[] = [];
  const redraw = perFrame(() => {
    if (signal.aborted) return;
    const now = samples.length ? samples[samples.length - 1].t : Date.now() / 1000;
    const series: Series[] = ["x", "y", "z"].map((axis, i) => ({
      name: `U${axis} (V)`,
      cls: `s-${axis}`,
      points: samples.filter((p) => p.u.length > i).map((p) => ({ x: p.t - now, y: p.u[i] })),
    }));
    drawPlot(plot, { xLabel: "time (s)", yLabel: "U (V)", xDomain: [-WINDOW_S, 0], empty: "waiting for samples" }, series);
  });
  redraw();

  const onSample = (sm: BenchSample) => {
    setText(angle, Number.isFinite(sm.angleDeg) ? `${sm.angleDeg.toFixed(4)}°` : DASH);
    setText(voltages, sm.uV.length ? sm.uV.map((v) => `${fixed(v, 6)} V`).join("  ") : DASH);
    const c = (v: number) => (Number.isFinite(v) ? `${v.toFixed(2)} °C` : DASH);
    setText(chamber, `air ${c(sm.temperatureC)} · block ${c(sm.blockTemperatureC)} · set point ${c(sm.setPointC)}`);
    setText(sampleError, sm.error ? `not read: ${sm.error}` : "");
    const parsed = Date.parse(sm.timeUtc);
    const t = (Number.isFinite(parsed) ? parsed : Date.now()) / 1000;
    samples.push({ t, u: sm.uV.slice() });
    while (samples.length && samples[0].t < t - WINDOW_S) samples.shift();
    redraw();
  };
  watchBench(5, signal, onSample, (t) => setText(error, t)).catch(() => undefined);
}

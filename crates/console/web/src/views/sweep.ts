// Temperature sweep view: air and block temperature against time, set point steps, soaks and the ETA.
import { RunState, type Run, type RunEvent } from "../../gen/trical/v1/bench_pb";
import { watchBench } from "../benchstream";
import { fill, h, perFrame, setText } from "../dom";
import { benchSeconds, DASH, duration, fixed, isTerminal, stateName, timeOfDay } from "../format";
import { drawPlot, plotElement, type Series, type VLine } from "../plot";
import type { Route } from "../router";
import { RunFollower } from "../runstream";

function secs(utc: string): number {
  const t = Date.parse(utc);
  return Number.isFinite(t) ? t / 1000 : NaN;
}

export function sweepView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const runId = route.arg;
  const error = h("p", { class: "error", testid: "sweep-error", role: "alert" });
  const info = h("p", { testid: "sweep-info" });
  const eta = h("p", { testid: "sweep-eta", class: "big" }, DASH);
  const plot = plotElement({ testid: "sweep-plot" });
  const soaks = h("ol", { testid: "sweep-soaks", class: "event-log" });
  root.append(h("h1", null, "Temperature sweep ", h("span", { class: "mono" }, runId)), error, info, eta);
  if (!runId) {
    setText(info, "no run given: open a run first");
    return;
  }
  const body = h("div", null, h("section", { class: "card" }, plot), h("section", { class: "card" }, h("h2", null, "Soak events"), soaks));
  root.append(body);

  let run: Run | null = null;
  let t0 = NaN;
  let etaS = 0;
  let etaAt = Date.now() / 1000;
  let state = RunState.UNSPECIFIED;
  const air: { t: number; y: number }[] = [];
  const liveAir: { t: number; y: number }[] = [];
  const liveBlock: { t: number; y: number }[] = [];
  const setPts: { t: number; y: number }[] = [];
  const vlines: { t: number; title: string }[] = [];
  let benchCtrl: AbortController | null = null;

  const redraw = perFrame(() => {
    if (signal.aborted || !run) return;
    const base = Number.isFinite(t0) ? t0 : air[0]?.t ?? liveAir[0]?.t ?? Date.now() / 1000;
    const m = (t: number) => (t - base) / 60;
    // The set point holds until the latest time shown.
    const lastT = Math.max(...[air, liveAir, liveBlock, setPts].map((l) => (l.length ? l[l.length - 1].t : -Infinity)), ...vlines.map((v) => v.t));
    const steps = setPts.slice();
    if (steps.length && lastT > steps[steps.length - 1].t) steps.push({ t: lastT, y: steps[steps.length - 1].y });
    const series: Series[] = [
      { name: "air at stops (°C)", cls: "s-air", dots: true, points: air.map((p) => ({ x: m(p.t), y: p.y, title: `${fixed(p.y, 2)} °C` })) },
      { name: "air live (°C)", cls: "s-air-live", points: liveAir.map((p) => ({ x: m(p.t), y: p.y })) },
      { name: "block (°C)", cls: "s-block", points: liveBlock.map((p) => ({ x: m(p.t), y: p.y })) },
      { name: "set point (°C)", cls: "s-set", step: true, dashed: true, points: steps.map((p) => ({ x: m(p.t), y: p.y, title: `set point ${p.y} °C` })) },
    ].filter((se) => se.points.length > 0);
    const lines: VLine[] = vlines.map((v) => ({ x: m(v.t), title: v.title, cls: "soak" }));
    drawPlot(plot, { xLabel: "time since the run started (min)", yLabel: "temperature (°C)", vlines: lines, empty: "no temperature yet", height: 300 }, series);
  });

  const showEta = () => {
    if (isTerminal(state) || etaS <= 0) {
      setText(eta, `remaining ${DASH}${isTerminal(state) ? ` (${stateName(state)})` : ""}`);
      return;
    }
    const end = new Date((etaAt + etaS) * 1000).toISOString();
    setText(eta, `remaining ${duration(benchSeconds(etaS))} · expected end ${timeOfDay(end).slice(0, 5)} UTC`);
  };

  const startBench = () => {
    if (benchCtrl || isTerminal(state)) return;
    benchCtrl = new AbortController();
    const ctrl = benchCtrl;
    signal.addEventListener("abort", () => ctrl.abort());
    watchBench(1, ctrl.signal, (sm) => {
      const t = secs(sm.timeUtc) || Date.now() / 1000;
      if (Number.isFinite(sm.temperatureC)) liveAir.push({ t, y: sm.temperatureC });
      if (Number.isFinite(sm.blockTemperatureC)) liveBlock.push({ t, y: sm.blockTemperatureC });
      if (Number.isFinite(sm.setPointC)) {
        const last = setPts[setPts.length - 1];
        if (!last || last.y !== sm.setPointC || t > last.t) setPts.push({ t, y: sm.setPointC });
      }
      redraw();
    }, (t) => setText(error, t)).catch(() => undefined);
  };

  const onRun = (r: Run) => {
    run = r;
    state = r.state;
    t0 = secs(r.createdUtc);
    if (r.etaS > 0 || isTerminal(r.state)) {
      etaS = r.etaS;
      etaAt = Date.now() / 1000;
    }
    if (r.setPointsC.length === 0) {
      setText(info, `run ${r.id} has no set points: it is not a temperature run`);
      body.hidden = true;
    } else {
      body.hidden = false;
      setText(info, `set points ${r.setPointsC.map((v) => `${v} °C`).join(", ")} · order ${r.order || "serpentine"} · ${stateName(r.state)}`);
      if (!isTerminal(r.state)) startBench();
    }
    showEta();
    redraw();
  };

  const onEvent = (ev: RunEvent) => {
    const t = secs(ev.timeUtc);
    const k = ev.kind;
    switch (k.case) {
      case "stateChanged":
        state = k.value;
        if (isTerminal(state)) benchCtrl?.abort();
        showEta();
        break;
      case "stopStarted":
        if (k.value.setPointC !== undefined) setPts.push({ t, y: k.value.setPointC });
        break;
      case "stopRecorded": {
        const r = k.value;
        if (Number.isFinite(r.temperatureC)) air.push({ t, y: r.temperatureC });
        if (r.stop?.setPointC !== undefined) setPts.push({ t, y: r.stop.setPointC });
        if (r.runEtaS > 0) {
          etaS = r.runEtaS;
          etaAt = Number.isFinite(t) ? t : Date.now() / 1000;
        }
        showEta();
        break;
      }
      case "soak":
        vlines.push({ t, title: `${timeOfDay(ev.timeUtc)} ${k.value}` });
        soaks.appendChild(h("li", { "data-seq": String(ev.seq), "data-time-utc": ev.timeUtc }, h("span", { class: "ev-time mono" }, timeOfDay(ev.timeUtc)), " ", k.value));
        break;
      default:
        return;
    }
    setPts.sort((a, b) => a.t - b.t);
    redraw();
  };

  new RunFollower(runId, signal, { run: onRun, event: onEvent, error: (t) => setText(error, t) }).follow();
  fill(soaks);
}

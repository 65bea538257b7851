// The stop being taken, live: each channel's approach to its settled value after the turn (the
// readings the daemon's settling detector judges, as it publishes them in stop_approach events),
// the exponential it fitted, the remainder it allows, and its verdict when it comes.
import type { ApproachJudgement, ApproachPoint, StopApproach } from "../../gen/trical/v1/bench_pb";
import { h, setText, throttled } from "../dom";
import { benchSeconds, seconds, simulatedClock, stopKey, stopText } from "../format";
import { drawPlot, plotElement, type Point, type Series } from "../plot";

const AXES = ["x", "y", "z"] as const;
const CURVE_POINTS = 60;

/** A card that draws the approach of the stop being taken; feed it every StopApproach. */
export interface ApproachCard {
  el: HTMLElement;
  onApproach(a: StopApproach): void;
}

export function approachCard(signal: AbortSignal): ApproachCard {
  const stopEl = h("span", { testid: "approach-stop", class: "mono" });
  const verdict = h("p", { testid: "approach-verdict", class: "approach-verdict" });
  const plots = AXES.map((axis) => plotElement({ testid: `approach-plot-${axis}`, "data-axis": axis }));
  const el = h(
    "section",
    // Hidden until a stop settles live (a fixed settle, or an ended run, has none).
    { class: "card approach", testid: "approach-card", hidden: true },
    h("h2", null, "Stop settling"),
    h("p", { class: "meta" }, "stop ", stopEl, ": each channel's readings since the turn (block means), the detector's fitted exponential and the remainder it allows"),
    verdict,
    h("div", { class: "approach-plots" }, ...plots),
  );

  let key = "";
  let points: ApproachPoint[] = [];
  let judgements: ApproachJudgement[] = [];
  let last: StopApproach | null = null;

  const redraw = throttled(() => {
    if (signal.aborted || !last) return;
    AXES.forEach((axis, c) => {
      const j = judgements[c];
      // Deviations from the value approached (the fit's, else the latest reading), µV: a
      // transient of microvolts on an output of volts.
      const ref = j && Number.isFinite(j.settledV) ? j.settledV : points.length ? points[points.length - 1].uV[c] : 0;
      const micro = (v: number) => (v - ref) * 1e6;
      const readings: Point[] = points.map((p) => ({ x: benchSeconds(p.tS), y: micro(p.uV[c]), title: `${seconds(benchSeconds(p.tS))}: U${axis} = ${p.uV[c]} V` }));
      const series: Series[] = [{ name: "readings", cls: `s-${axis}`, dots: true, line: false, points: readings }];
      plots[c].setAttribute("data-points", String(readings.length));
      plots[c].setAttribute("data-fitted", String(Boolean(j && Number.isFinite(j.settledV))));
      if (j && Number.isFinite(j.settledV) && points.length > 1) {
        const t0 = points[0].tS;
        const t1 = Math.max(points[points.length - 1].tS, j.judgedAtS);
        const curve: Point[] = [];
        for (let i = 0; i <= CURVE_POINTS; i++) {
          const t = t0 + ((t1 - t0) * i) / CURVE_POINTS;
          const v = j.tauS > 0 ? j.amplitudeV * Math.exp(-t / j.tauS) : 0;
          curve.push({ x: benchSeconds(t), y: v * 1e6 });
        }
        series.push({ name: "fit", cls: "s-fit", points: curve });
        if (Number.isFinite(j.allowedV)) {
          const edge = (sign: number): Point[] => [
            { x: benchSeconds(t0), y: sign * j.allowedV * 1e6 },
            { x: benchSeconds(t1), y: sign * j.allowedV * 1e6 },
          ];
          series.push({ name: "+allowed", cls: "s-limit", dashed: true, points: edge(1) });
          series.push({ name: "−allowed", cls: "s-limit", dashed: true, points: edge(-1) });
        }
        plots[c].setAttribute("data-tau-s", String(j.tauS));
        plots[c].setAttribute("data-settled", String(j.settled));
      }
      drawPlot(
        plots[c],
        {
          title: `U${axis}${j ? (j.settled ? ": settled" : ": settling") : ""}`,
          xLabel: simulatedClock() ? "time since the turn (simulated s)" : "time since the turn (s)",
          yLabel: "U − settled (µV)",
          width: 440,
          height: 240,
          empty: "waiting for readings",
        },
        series,
      );
    });
  }, 250);

  const onApproach = (a: StopApproach) => {
    const k = stopKey(a.stop);
    if (a.first || k !== key) {
      key = k;
      points = [];
      judgements = [];
    }
    points.push(...a.points);
    if (a.judgements.length === 3) judgements = a.judgements;
    last = a;
    el.hidden = false;
    setText(stopEl, stopText(a.stop));
    el.setAttribute("data-phase", a.phase);
    el.setAttribute("data-stop", k);
    if (a.phase === "settling") {
      verdict.removeAttribute("data-settle-s");
      setText(verdict, `settling: ${seconds(benchSeconds(points.length ? points[points.length - 1].tS : 0))} since the turn`);
      verdict.className = "approach-verdict";
    } else {
      verdict.setAttribute("data-settle-s", String(a.settleS));
      verdict.setAttribute("data-settled", String(a.settled));
      setText(verdict, a.settled ? `settled in ${seconds(benchSeconds(a.settleS))}${a.phase === "averaging" ? ", averaging the mean" : ", mean averaged"}` : `NOT settled within the limit (${seconds(benchSeconds(a.settleS))}): recorded as a deviation`);
      verdict.className = a.settled ? "approach-verdict ok" : "approach-verdict warn";
    }
    redraw();
  };
  return { el, onApproach };
}

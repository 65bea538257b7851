// Unit history view: each coefficient across a unit's calibrations with its own U (k as the
// result states it), and the changes the daemon judged (GetUnitHistory's changes: the En number
// of consecutive results, trical_solver::comparison). Nothing is judged here.
import type { Calibration, ControlChart, JudgedChange, UnitHistory } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { COEFFICIENTS, flat } from "../coefficients";
import { fill, h, setText } from "../dom";
import { dateTime, sig, stateName } from "../format";
import { drawPlot, plotElement, type Series } from "../plot";
import type { Route } from "../router";

/** A calibration's coefficient `name` as its result states it: U and k, when it has a budget. */
function expanded(c: Calibration, name: string): { u: number; k: number } | undefined {
  const found = c.compared.find((x) => x.name === name);
  return found ? { u: found.expandedUncertainty, k: found.coverageFactor } : undefined;
}

/** A check standard's chart as the daemon drew it up: value − reference, the action limits (|En| = 1), the EWMA and its limits. */
function chartFigure(c: ControlChart): HTMLElement {
  const svg = plotElement({ testid: "control-chart", "data-name": c.coefficient, "data-bench": c.benchId });
  const micro = (v: number) => (v - c.reference) * 1e6;
  const xs = c.points.map((_, i) => i + 1);
  const out = c.points.filter((p) => p.outOfControl).length;
  const series: Series[] = [
    {
      name: "calibration",
      cls: "s-hist",
      dots: true,
      line: false,
      points: c.points.map((p, i) => ({
        x: xs[i],
        y: micro(p.value),
        mark: p.outOfControl !== "",
        title: `${p.runId} ${dateTime(p.createdUtc)}: ${c.coefficient} = ${p.value} ${c.unit}, En ${sig(p.en, 3)}${p.outOfControl ? ` — out of control: ${p.outOfControl}` : ""}`,
      })),
    },
    { name: "|En| = 1", cls: "s-limit", dashed: true, points: c.points.slice(1).map((p, i) => ({ x: xs[i + 1], y: p.limit * 1e6 })) },
    { name: "", cls: "s-limit", dashed: true, points: c.points.slice(1).map((p, i) => ({ x: xs[i + 1], y: -p.limit * 1e6 })) },
    { name: "EWMA", cls: "s-ewma", points: c.points.map((p, i) => ({ x: xs[i], y: micro(p.ewma) })) },
    { name: "EWMA limits", cls: "s-ewma-limit", dashed: true, points: c.points.slice(1).map((p, i) => ({ x: xs[i + 1], y: p.ewmaLimit * 1e6 })) },
    { name: "", cls: "s-ewma-limit", dashed: true, points: c.points.slice(1).map((p, i) => ({ x: xs[i + 1], y: -p.ewmaLimit * 1e6 })) },
  ];
  drawPlot(
    svg,
    {
      title: `${c.coefficient} on bench ${c.benchId}${out ? ` — ${out} out of control` : ""}`,
      xLabel: "calibration (date order)",
      yLabel: `value − reference (µ${c.unit})`,
      width: 420,
      height: 240,
      xDomain: [0.5, Math.max(1, c.points.length) + 0.5],
      xTicks: xs.map((x) => ({ x, label: String(x) })),
      empty: "no calibration",
    },
    series.filter((se) => se.name !== "" || se.points.length > 0),
  );
  return h("figure", { class: "history-fig" }, svg);
}

function render(hist: UnitHistory, plots: HTMLElement, list: HTMLElement, checks: HTMLElement, info: HTMLElement, charts: HTMLElement): void {
  const cals: Calibration[] = hist.calibrations;
  const values = cals.map((c) => flat(c.coefficients));
  const all: JudgedChange[] = hist.changes;
  const significant = all.filter((c) => c.significant);
  const position = new Map(cals.map((c, n) => [c.run?.id ?? "", n]));
  const markedAt = new Set(significant.map((c) => `${c.coefficient}/${position.get(c.toRun)}`));
  setText(
    info,
    `${cals.length} calibration${cals.length === 1 ? "" : "s"} of ${hist.unitSerial} (${hist.source || "this bench"})${hist.truncated ? ", older ones left out" : ""}`,
  );
  const dates = cals.map((c) => (c.run?.createdUtc ?? "").slice(0, 10));
  fill(
    plots,
    COEFFICIENTS.map((name, i) => {
      const svg = plotElement({ testid: "history-plot", "data-name": name.field });
      const series: Series[] = [
        {
          name: name.label,
          cls: "s-hist",
          dots: true,
          points: cals
            .map((c, n) => ({ c, n }))
            .filter(({ n }) => values[n].length === 12)
            .map(({ c, n }) => {
              const u = expanded(c, name.label);
              return {
                x: n + 1,
                y: values[n][i],
                err: u?.u,
                mark: markedAt.has(`${name.label}/${n}`),
                title: `${c.run?.id ?? ""} ${dateTime(c.run?.createdUtc ?? "")}: ${name.label} = ${values[n][i]} ${name.unit}${u ? ` ± ${sig(u.u, 3)} (U, k = ${sig(u.k, 3)})` : ""}`,
              };
            }),
        },
      ];
      drawPlot(
        svg,
        {
          title: `${name.label} (${name.unit})`,
          xLabel: "calibration (date order)",
          yLabel: name.unit,
          width: 420,
          height: 220,
          xDomain: [0.5, Math.max(1, cals.length) + 0.5],
          xTicks: cals.map((_, n) => ({ x: n + 1, label: cals.length > 6 ? String(n + 1) : dates[n] || String(n + 1) })),
          empty: "no calibration",
        },
        series,
      );
      return h("figure", { class: "history-fig" }, svg);
    }),
  );
  fill(
    list,
    significant.length
      ? significant.map((c) => {
          const n = COEFFICIENTS.find((x) => x.label === c.coefficient) ?? COEFFICIENTS[0];
          return h(
            "li",
            { "data-name": n.field, "data-from-run": c.fromRun, "data-to-run": c.toRun, "data-en": String(c.en), class: "significant" },
            `${n.label}: ${c.fromRun} → ${c.toRun} changed by ${sig(c.delta, 4)} ${n.unit}, En ${sig(c.en, 3)} (the difference's U ${sig(c.expandedUncertainty, 3)} ${n.unit})`,
          );
        })
      : h(
          "li",
          { class: "none" },
          all.length ? (all.some((c) => c.judged) ? "no significant change" : "no result with expanded uncertainties to judge by") : "fewer than two calibrations with coefficients",
        ),
  );
  charts.hidden = !hist.checkStandard;
  fill(charts, hist.checkStandard ? [h("h2", null, "Check standard: control charts"), h("div", { class: "history-plots" }, hist.charts.map(chartFigure))] : []);
  fill(
    checks,
    hist.checks.length
      ? hist.checks.map((r) =>
          h(
            "li",
            { "data-run-id": r.id },
            h("a", { href: `#/result/${encodeURIComponent(r.id)}` }, r.id),
            ` ${dateTime(r.createdUtc)} · ${stateName(r.state)} · checks ${r.coefficientsFromRun || "–"}${r.benchId ? ` · bench ${r.benchId}` : ""}`,
          ),
        )
      : h("li", { class: "none" }, "no check runs"),
  );
}

export function historyView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "history-error", role: "alert" });
  const serial = h("input", { type: "text", testid: "history-serial", placeholder: "unit serial", value: route.arg });
  const go = h("button", { type: "submit", class: "primary", testid: "history-load" }, "Show");
  const info = h("p", { testid: "history-info" });
  const plots = h("div", { class: "history-plots" });
  const list = h("ul", { testid: "history-changes", class: "changes" });
  const checks = h("ul", { testid: "history-checks" });
  const charts = h("section", { class: "card", testid: "history-charts", hidden: true });
  const form = h("form", { class: "filters" }, h("label", null, h("span", { class: "label" }, "unit serial"), serial), h("div", { class: "actions" }, go));
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const v = serial.value.trim();
    if (v) location.hash = `#/history/${encodeURIComponent(v)}`;
  });
  root.append(
    h("h1", null, "Unit history"),
    form,
    error,
    info,
    h("section", { class: "card" }, h("h2", null, "Significant changes (|En| ≥ 1, each result's own U)"), list),
    plots,
    charts,
    h("section", { class: "card" }, h("h2", null, "Check runs"), checks),
  );
  if (!route.arg) return;
  client.getUnitHistory({ unitSerial: route.arg, limit: 50 }, { signal }).then(
    (hist) => render(hist, plots, list, checks, info, charts),
    (e) => {
      if (!isAbort(e, signal)) setText(error, errorText(e));
    },
  );
}

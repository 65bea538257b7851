// Unit history view: each coefficient across a unit's calibrations with U = 2·std, significant changes flagged.
import type { Calibration, UnitHistory } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { COEFFICIENTS, flat } from "../coefficients";
import { fill, h, setText } from "../dom";
import { dateTime, sig, stateName } from "../format";
import { drawPlot, plotElement, type Series } from "../plot";
import type { Route } from "../router";

/** The CLI's coverage factor (crates/cli/src/history.rs COVERAGE_K). */
const COVERAGE_K = 2;

export interface Change {
  index: number;
  from: number;
  to: number;
  delta: number;
  expanded: number | null;
  significant: boolean;
}

/** As `trical history`: consecutive pairs with 12 values each; U = k·hypot(u1, u2) when both have 12 stds. */
export function changes(values: number[][], stds: number[][]): Change[] {
  const out: Change[] = [];
  for (let n = 0; n + 1 < values.length; n++) {
    const a = values[n], b = values[n + 1];
    if (a.length !== 12 || b.length !== 12) continue;
    for (let i = 0; i < 12; i++) {
      const delta = b[i] - a[i];
      const expanded = stds[n].length === 12 && stds[n + 1].length === 12 ? COVERAGE_K * Math.hypot(stds[n][i], stds[n + 1][i]) : null;
      out.push({ index: i, from: n, to: n + 1, delta, expanded, significant: expanded !== null && Math.abs(delta) > expanded });
    }
  }
  return out;
}

function render(hist: UnitHistory, plots: HTMLElement, list: HTMLElement, checks: HTMLElement, info: HTMLElement): void {
  const cals: Calibration[] = hist.calibrations;
  const values = cals.map((c) => flat(c.coefficients));
  const stds = cals.map((c) => flat(c.std));
  const all = changes(values, stds);
  const significant = all.filter((c) => c.significant);
  const markedAt = new Set(significant.map((c) => `${c.index}/${c.to}`));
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
            .map(({ c, n }) => ({
              x: n + 1,
              y: values[n][i],
              err: stds[n].length === 12 ? COVERAGE_K * stds[n][i] : undefined,
              mark: markedAt.has(`${i}/${n}`),
              title: `${c.run?.id ?? ""} ${dateTime(c.run?.createdUtc ?? "")}: ${name.label} = ${values[n][i]} ${name.unit}${stds[n].length === 12 ? ` ± ${sig(COVERAGE_K * stds[n][i], 3)} (U, k=2)` : ""}`,
            })),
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
          const n = COEFFICIENTS[c.index];
          const from = cals[c.from].run?.id ?? "";
          const to = cals[c.to].run?.id ?? "";
          return h(
            "li",
            { "data-name": n.field, "data-from-run": from, "data-to-run": to, class: "significant" },
            `${n.label}: ${from} → ${to} changed by ${sig(c.delta, 4)} ${n.unit}, beyond U = ${sig(c.expanded ?? NaN, 3)} ${n.unit} (k=2)`,
          );
        })
      : h("li", { class: "none" }, all.length ? "no significant change" : "fewer than two calibrations with coefficients"),
  );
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
    h("section", { class: "card" }, h("h2", null, "Significant changes (|Δ| > 2·√(u₁² + u₂²))"), list),
    plots,
    h("section", { class: "card" }, h("h2", null, "Check runs"), checks),
  );
  if (!route.arg) return;
  client.getUnitHistory({ unitSerial: route.arg, limit: 50 }, { signal }).then(
    (hist) => render(hist, plots, list, checks, info),
    (e) => {
      if (!isAbort(e, signal)) setText(error, errorText(e));
    },
  );
}

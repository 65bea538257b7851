// Comparison view: each coefficient's En number between two calibrations of a unit (CompareUnit:
// the daemon picks the pair, judges and names the sources both budgets share; nothing is
// computed here). #/compare/UNIT, optionally ?a=RUN&b=RUN.
import type { UnitComparison } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { fill, h, setText } from "../dom";
import { sig } from "../format";
import type { Route } from "../router";

function render(c: UnitComparison, info: HTMLElement, table: HTMLElement, shared: HTMLElement): void {
  const run = (side: "a" | "b") => {
    const r = c[side]?.run;
    return r ? `${r.id} (bench ${r.benchId})` : "";
  };
  const signals = c.coefficients.filter((e) => e.signal).length;
  setText(info, `${c.unitSerial}: ${c.chosen} (${c.source}) — a = ${run("a")}, b = ${run("b")}; |En| ≥ 1 for ${signals} of ${c.coefficients.length}`);
  fill(
    table,
    h("tr", null, ...["Coefficient", "Unit", "a", "U(a), k", "b", "U(b), k", "En"].map((t) => h("th", null, t))),
    c.coefficients.map((e) =>
      h(
        "tr",
        { "data-name": e.name, "data-en": String(e.en), class: e.signal ? "significant" : undefined },
        h("td", null, e.name),
        h("td", null, e.unit),
        h("td", { class: "num" }, sig(e.valueA, 9)),
        h("td", { class: "num" }, `${sig(e.expandedUncertaintyA, 2)}, k = ${sig(e.coverageFactorA, 3)}`),
        h("td", { class: "num" }, sig(e.valueB, 9)),
        h("td", { class: "num" }, `${sig(e.expandedUncertaintyB, 2)}, k = ${sig(e.coverageFactorB, 3)}`),
        h("td", { class: "num" }, `${e.en >= 0 ? "+" : ""}${sig(e.en, 3)}${e.signal ? " *" : ""}`),
      ),
    ),
  );
  const names = [...new Set(c.coefficients.flatMap((e) => e.shared))].sort();
  fill(shared, names.length ? names.map((n) => h("li", null, n)) : h("li", { class: "none" }, "none: the two results share no source"));
}

export function compareView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "compare-error", role: "alert" });
  const serial = h("input", { type: "text", testid: "compare-serial", placeholder: "unit serial", value: route.arg });
  const go = h("button", { type: "submit", class: "primary", testid: "compare-load" }, "Compare");
  const info = h("p", { testid: "compare-info" });
  const table = h("table", { class: "compact", testid: "compare-table" });
  const shared = h("ul", { testid: "compare-shared" });
  const form = h("form", { class: "filters" }, h("label", null, h("span", { class: "label" }, "unit serial"), serial), h("div", { class: "actions" }, go));
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const v = serial.value.trim();
    if (v) location.hash = `#/compare/${encodeURIComponent(v)}`;
  });
  root.append(
    h("h1", null, "Compare calibrations"),
    form,
    error,
    info,
    h("section", { class: "card" }, h("h2", null, "En = (a − b) / √(U(a)² + U(b)² − shared), |En| ≥ 1 a signal (ISO 13528 9.7)"), table),
    h("section", { class: "card" }, h("h2", null, "Sources both results share (removed from the denominator)"), shared),
  );
  if (!route.arg) return;
  const runA = route.query.get("a") ?? "";
  const runB = route.query.get("b") ?? "";
  client.compareUnit({ unitSerial: route.arg, runA, runB }, { signal }).then(
    (c) => render(c, info, table, shared),
    (e) => {
      if (!isAbort(e, signal)) setText(error, errorText(e));
    },
  );
}

// Result view: coefficients with u and U, gravity check, residuals, certificate documents, approve, resolve.
import type { CertificateDocuments, RunResult } from "../../gen/trical/v1/bench_pb";
import { actionButton } from "../access";
import { client, errorText, isAbort } from "../api";
import { COEFFICIENTS, flat } from "../coefficients";
import { fill, h, select, setText } from "../dom";
import { DASH, dateTime, fixed, sig } from "../format";
import { drawPlot, plotElement, type Series } from "../plot";
import type { Route } from "../router";

interface Budget {
  k?: number;
  expanded?: number;
}

/** Per coefficient, the coverage factor and expanded uncertainty the report's GUM budget gives. */
function budgets(report: Record<string, unknown> | null): Budget[] {
  const u = report?.uncertainty as { budget?: { coverage_factor?: number; expanded_uncertainty?: number }[] } | undefined;
  if (!u || !Array.isArray(u.budget)) return [];
  return u.budget.slice(0, 12).map((b) => ({ k: b.coverage_factor, expanded: b.expanded_uncertainty }));
}

function parseReport(json: string): Record<string, unknown> | null {
  try {
    const v = JSON.parse(json);
    return v && typeof v === "object" ? v : null;
  } catch {
    return null;
  }
}

function coefficientTable(r: RunResult, report: Record<string, unknown> | null): HTMLElement {
  const values = flat(r.coefficients);
  const stds = flat(r.std);
  const b = budgets(report);
  const ks = COEFFICIENTS.map((_, i) => (b[i]?.k && Number.isFinite(b[i].k) ? (b[i].k as number) : 2));
  const allTwo = ks.every((k) => Math.abs(k - 2) < 1e-9);
  const head = ["channel", "coefficient", "value", "unit", "u", allTwo ? "U (k=2)" : "U", ...(allTwo ? [] : ["k"])];
  const rows = COEFFICIENTS.map((c, i) => {
    const v = values[i];
    const u = stds[i];
    const k = ks[i];
    const U = b[i]?.expanded !== undefined && Number.isFinite(b[i].expanded) ? (b[i].expanded as number) : u !== undefined ? k * u : undefined;
    const channel = i < 3 ? "xyz"[i] : "xyz"[Math.floor((i - 3) / 3)];
    return h(
      "tr",
      { "data-name": c.field, class: i < 3 ? "bias" : "" },
      h("td", null, channel),
      h("td", null, c.label, i < 3 ? " (bias)" : ""),
      h("td", { testid: "coef", "data-name": c.field, "data-value": v === undefined ? "" : String(v), class: "num mono" }, sig(v, 9)),
      h("td", null, c.unit),
      h("td", { class: "num mono", "data-u": u === undefined ? "" : String(u) }, u === undefined ? DASH : sig(u, 3)),
      h("td", { class: "num mono", "data-expanded": U === undefined ? "" : String(U) }, U === undefined ? DASH : sig(U, 3)),
      ...(allTwo ? [] : [h("td", { class: "num mono" }, k.toFixed(2))]),
    );
  });
  // Channel order: x's U0 and K row, then y's, then z's.
  const order = [0, 3, 4, 5, 1, 6, 7, 8, 2, 9, 10, 11];
  return h(
    "table",
    { testid: "result-coefficients", class: "grid-table coefficients" },
    h("thead", null, h("tr", null, ...head.map((t) => h("th", null, t)))),
    h("tbody", null, order.map((i) => rows[i])),
  );
}

function residualPlot(report: Record<string, unknown> | null): SVGElement | HTMLElement {
  const res = report?.residuals as { row?: number; residual_v?: number[] }[] | undefined;
  if (!Array.isArray(res) || !res.length) return h("p", { class: "muted", testid: "result-residuals-none" }, "no residuals in the report");
  const svg = plotElement({ testid: "result-residual-plot" });
  const series: Series[] = ["x", "y", "z"].map((a, i) => ({
    name: `U${a} residual (V)`,
    cls: `s-${a}`,
    dots: true,
    line: false,
    points: res
      .filter((r) => Array.isArray(r.residual_v) && typeof r.row === "number")
      .map((r) => ({ x: r.row as number, y: (r.residual_v as number[])[i], title: `row ${r.row}: ${(r.residual_v as number[])[i]} V` })),
  }));
  drawPlot(svg, { xLabel: "data row", yLabel: "residual (V)" }, series);
  return svg;
}

export function resultView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const runId = route.arg;
  const error = h("p", { class: "error", testid: "result-error", role: "alert" });
  const body = h("div", { class: "result-body" });
  const docs = h("div", { class: "documents", testid: "result-documents" });
  root.append(h("h1", null, "Result ", h("span", { class: "mono" }, runId)), error, body, docs);
  if (!runId) {
    setText(error, "no run given");
    return;
  }
  const fail = (e: unknown) => {
    if (!isAbort(e, signal)) setText(error, errorText(e));
  };

  let certId = "";
  const getCert = (): Promise<CertificateDocuments> => client.getCertificate({ runId }, { signal });

  const certBtn = h("button", { type: "button", testid: "result-certificate" }, "Certificate");
  const dccBtn = h("button", { type: "button", testid: "result-dcc" }, "Download DCC (XML)");
  const passBtn = h("button", { type: "button", testid: "result-passport" }, "Passport");
  certBtn.addEventListener("click", () =>
    getCert().then((c) => {
      setText(error, "");
      const frame = h("iframe", { testid: "certificate-frame", sandbox: "", title: `certificate ${c.certificateId}`, class: "certificate" });
      frame.srcdoc = c.reportHtml;
      fill(docs, h("h2", null, `Certificate ${c.certificateId}${c.draft ? " (DRAFT)" : ""}`), frame);
    }, fail),
  );
  dccBtn.addEventListener("click", () =>
    getCert().then((c) => {
      setText(error, "");
      const url = URL.createObjectURL(new Blob([c.dccXml], { type: "application/xml" }));
      const a = h("a", { href: url, download: `${c.certificateId || certId || runId}.dcc.xml`, hidden: true });
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    }, fail),
  );
  passBtn.addEventListener("click", () =>
    getCert().then((c) => {
      setText(error, "");
      fill(docs, h("h2", null, `Passport ${c.certificateId}`), h("pre", { testid: "passport", class: "passport" }, c.passportTxt));
    }, fail),
  );

  const approveBy = h("input", { type: "text", testid: "approve-by", placeholder: "approver's name", maxlength: 256, required: true });
  const approve = actionButton("Approve", "result-approve", route.query, () => {
    const by = approveBy.value.trim();
    if (!by) {
      setText(error, "by: the approver's name is required");
      approveBy.focus();
      return;
    }
    client.approve({ runId, by }, { signal }).then((r) => {
      setText(error, "");
      show(r);
      load();
    }, fail);
  }, { class: "act primary" });
  const solver = select({ testid: "resolve-solver" }, [["closed-form", "closed-form"], ["least-squares", "least-squares"], ["mounting-aware", "mounting-aware"]], "least-squares");
  const model = select({ testid: "resolve-model" }, [["", "run's model"], ["linear", "linear"], ["second-order", "second-order"], ["auto", "auto"]]);
  const resolve = actionButton("Re-solve", "result-resolve", route.query, () => {
    client.resolve({ runId, solver: solver.value, model: model.value }, { signal }).then((r) => {
      setText(error, "");
      show(r);
      load();
    }, fail);
  });

  const show = (r: RunResult) => {
    certId = r.certificateId;
    const report = parseReport(r.reportJson);
    const g = r.gravityCheck;
    const non = Object.entries(r.nonOrthogonalityArcsec);
    const unit = (report?.unit_serial as string | undefined) ?? "";
    fill(
      body,
      h(
        "dl",
        { class: "facts" },
        h("dt", null, "solver"), h("dd", { testid: "result-solver" }, r.solver + (report?.model ? ` · ${String(report.model)} model` : "")),
        h("dt", null, "certificate"), h("dd", { testid: "result-certificate-id", class: "mono" }, r.certificateId || DASH),
        h("dt", null, "approved by"), h("dd", { testid: "result-approved-by" }, r.approvedBy),
        h("dt", null, "approved (UTC)"), h("dd", { testid: "result-approved-utc" }, r.approvedUtc ? dateTime(r.approvedUtc) : ""),
        h("dt", null, "g (m/s²)"), h("dd", { class: "mono" }, fixed(r.gMps2, 6)),
        r.coefficientsFromRun ? [h("dt", null, "coefficients from"), h("dd", null, h("a", { href: `#/result/${encodeURIComponent(r.coefficientsFromRun)}` }, r.coefficientsFromRun))] : null,
      ),
      h("section", { class: "card" }, h("h2", null, "Coefficients"), h("div", { class: "table-wrap" }, coefficientTable(r, report))),
      h(
        "section",
        { class: "card" },
        h("h2", null, "Gravity check"),
        g
          ? h(
              "p",
              { testid: "result-gravity", class: g.pass ? "pass" : "fail", "data-pass": String(g.pass) },
              h("strong", null, g.pass ? "pass" : "fail"),
              ` · worst deviation ${fixed(g.worstDeviationG * 1e6, 1)} µg · admissible ${fixed(g.gAdmissibleG * 1e6, 1)} µg · ${g.magnitudeG.length} attitudes`,
            )
          : h("p", { testid: "result-gravity" }, DASH),
        h("h2", null, "Non-orthogonality (″ = arcsec)"),
        h(
          "p",
          { testid: "result-nonorthogonality", class: "mono" },
          non.length ? non.map(([k, v]) => `${k} ${fixed(v, 2)}″`).join(" · ") : DASH,
        ),
        Number.isFinite(r.shaftTiltArcsec) && r.shaftTiltArcsec !== 0 ? h("p", null, `shaft tilt ${fixed(r.shaftTiltArcsec, 2)}″`) : null,
        h("p", { testid: "result-residual-rms" }, `residual RMS ${sig(r.residualRmsV, 3)} V`),
        r.outlierRows.length ? h("p", { class: "warn" }, `outlier rows: ${r.outlierRows.join(", ")}`) : null,
        r.suspectAngleRows.length ? h("p", { class: "warn" }, `suspect angle rows: ${r.suspectAngleRows.join(", ")}`) : null,
      ),
      h("section", { class: "card" }, h("h2", null, "Residuals"), residualPlot(report)),
      h(
        "section",
        { class: "card" },
        h("h2", null, "Documents"),
        h("div", { class: "actions" }, certBtn, dccBtn, passBtn),
        h("h2", null, "Approve"),
        h("div", { class: "actions" }, approveBy, approve.wrap),
        h("h2", null, "Re-solve"),
        h("div", { class: "actions" }, solver, model, resolve.wrap),
        h("p", { class: "links" },
          h("a", { href: `#/run/${encodeURIComponent(runId)}`, testid: "result-run-link" }, "run and events"),
          unit ? [" · ", h("a", { href: `#/history/${encodeURIComponent(unit)}`, testid: "result-history-link" }, `history of ${unit}`)] : null,
        ),
      ),
    );
  };

  const historyLink = (serial: string) => {
    const a = body.querySelector<HTMLAnchorElement>('[data-testid="result-history-link"]');
    if (a || !serial) return;
    const links = body.querySelector(".links");
    links?.append(" · ", h("a", { href: `#/history/${encodeURIComponent(serial)}`, testid: "result-history-link" }, `history of ${serial}`));
  };

  const load = () =>
    client.getResult({ runId }, { signal }).then((r) => {
      setText(error, "");
      show(r);
      client.getRun({ runId }, { signal }).then((run) => historyLink(run.unitSerial), fail);
    }, fail);
  load();
}

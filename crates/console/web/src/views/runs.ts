// Runs view: ListRuns with filters and paging; a row opens the run (or its result when completed).
import type { MessageInitShape } from "@bufbuild/protobuf";
import { RunState, type ListRunsRequestSchema, type Run } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { field, fill, h, select, setText } from "../dom";
import { dateTime, stateName } from "../format";
import type { Route } from "../router";

const PAGE_SIZE = 50;

function runHref(r: Run): string {
  return r.state === RunState.COMPLETED ? `#/result/${encodeURIComponent(r.id)}` : `#/run/${encodeURIComponent(r.id)}`;
}

/** YYYY-MM-DD (a local date picker's value) as the RFC 3339 UTC start of that day, plus `days`. */
function dayStart(date: string, days = 0): string {
  if (!date) return "";
  const d = new Date(`${date}T00:00:00Z`);
  d.setUTCDate(d.getUTCDate() + days);
  return d.toISOString().replace(/\.\d{3}Z$/, "Z");
}

export function runsView(root: HTMLElement, _route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "runs-error", role: "alert" });
  const unit = h("input", { type: "text", testid: "runs-unit" });
  const states: [string, string][] = [["0", "any"]];
  for (const v of Object.values(RunState)) if (typeof v === "number" && v !== 0) states.push([String(v), stateName(v)]);
  const state = select({ testid: "runs-state" }, states, "0");
  const plan = h("input", { type: "text", testid: "runs-plan", placeholder: "standard, extended, check, custom text" });
  const after = h("input", { type: "date", testid: "runs-created-after" });
  const before = h("input", { type: "date", testid: "runs-created-before" });
  const all = h("input", { type: "checkbox", testid: "runs-all-benches" });
  const apply = h("button", { type: "submit", testid: "runs-apply", class: "primary" }, "Search");
  const tbody = h("tbody");
  const table = h(
    "table",
    { testid: "runs-table", class: "grid-table clickable" },
    h("thead", null, h("tr", null, ...["id", "unit", "plan", "state", "stops", "created (UTC)", "operator"].map((t) => h("th", null, t)))),
    tbody,
  );
  const pageInfo = h("span", { class: "page-info", testid: "runs-page" });
  const first = h("button", { type: "button", testid: "runs-first", hidden: true }, "First page");
  const next = h("button", { type: "button", testid: "runs-next", hidden: true }, "Next page");

  let page = 1;
  let nextToken = "";
  let filters: MessageInitShape<typeof ListRunsRequestSchema> = {};

  const load = (token: string) => {
    setText(error, "");
    client.listRuns({ ...filters, pageSize: PAGE_SIZE, pageToken: token }, { signal }).then(
      (res) => {
        nextToken = res.nextPageToken;
        next.hidden = !nextToken;
        first.hidden = page === 1;
        setText(pageInfo, `page ${page} · ${res.runs.length} run${res.runs.length === 1 ? "" : "s"}`);
        fill(
          tbody,
          res.runs.map((r) => {
            const href = runHref(r);
            return h(
              "tr",
              { "data-run-id": r.id, "data-state": stateName(r.state), onclick: () => (location.hash = href) },
              h("td", { class: "mono" }, h("a", { href }, r.id)),
              h("td", null, r.unitSerial),
              h("td", null, r.plan),
              h("td", null, h("span", { class: `state state-${stateName(r.state)}` }, stateName(r.state))),
              h("td", null, `${r.stopsDone} / ${r.stopsTotal}`),
              h("td", null, dateTime(r.createdUtc)),
              h("td", null, r.operator),
            );
          }),
        );
        if (!res.runs.length) tbody.appendChild(h("tr", { class: "empty" }, h("td", { colspan: 7 }, "no runs")));
      },
      (e) => {
        if (!isAbort(e, signal)) setText(error, errorText(e));
      },
    );
  };

  const form = h(
    "form",
    { class: "filters" },
    field("unit serial", unit),
    field("state", state),
    field("plan", plan),
    field("created from (UTC date)", after),
    field("created to (incl.)", before),
    h("label", { class: "check" }, all, "all benches"),
    h("div", { class: "actions" }, apply),
  );
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    filters = {
      unitSerial: unit.value.trim(),
      state: Number(state.value) as RunState,
      plan: plan.value.trim(),
      createdAfter: dayStart(after.value),
      createdBefore: dayStart(before.value, 1),
      allBenches: all.checked,
    };
    page = 1;
    load("");
  });
  next.addEventListener("click", () => {
    if (!nextToken) return;
    page++;
    load(nextToken);
  });
  first.addEventListener("click", () => {
    page = 1;
    load("");
  });
  root.append(h("h1", null, "Runs"), form, error, h("div", { class: "table-wrap" }, table), h("div", { class: "actions" }, pageInfo, first, next));
  load("");
}

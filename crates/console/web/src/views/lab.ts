// Lab view: every bench of the lab as it last reported itself to the lab database (GetLab):
// state, unit, stops done, ETA, last fault, the open prompt and the age of its last word, with
// a link to each bench's own console. Refreshed every 2 s.
import { RunState, type Lab, type LabBench } from "../../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "../api";
import { fill, h, setText } from "../dom";
import { DASH, duration, stateName } from "../format";
import type { Route } from "../router";

const REFRESH_MS = 2000;
/** A bench silent for longer than this is marked stale (it reports every second). */
const STALE_S = 10;

function benchRow(b: LabBench): HTMLElement {
  const idle = !b.runId;
  const state = idle ? "idle" : stateName(b.state);
  const stale = b.ageS > STALE_S;
  // The bench's own time: its ETA in its simulated seconds when its clock is compressed.
  const eta = idle || b.etaS <= 0 ? DASH : duration(b.etaS / (b.timeScale > 0 ? b.timeScale : 1));
  return h(
    "tr",
    {
      "data-bench": b.benchId,
      "data-state": state,
      "data-run": b.runId,
      class: [stale ? "stale" : "", b.state === RunState.AWAITING_OPERATOR ? "waiting" : "", b.lastFault ? "faulted" : ""].filter(Boolean).join(" ") || undefined,
    },
    h("td", null, b.consoleUrl ? h("a", { href: b.consoleUrl, testid: "lab-console-link" }, b.benchId) : b.benchId),
    h("td", { class: `state state-${state}` }, state),
    h("td", null, b.unitSerial || DASH),
    h("td", { class: "num" }, idle ? DASH : `${b.stopsDone} / ${b.stopsTotal}`),
    h("td", { class: "num" }, eta),
    h("td", { class: "lab-prompt", testid: "lab-prompt" }, b.prompt || DASH),
    h("td", { class: "last-error" }, b.lastFault || ""),
    h("td", { class: "num", title: b.reportedUtc }, Number.isFinite(b.ageS) ? `${Math.max(0, Math.round(b.ageS))} s${stale ? " (stale)" : ""}` : DASH),
  );
}

export function labView(root: HTMLElement, _route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "lab-error", role: "alert" });
  const note = h("p", { class: "meta", testid: "lab-note" });
  const body = h("tbody", { testid: "lab-benches" });
  root.append(
    h("h1", null, "Lab"),
    error,
    note,
    h(
      "div",
      { class: "table-wrap" },
      h(
        "table",
        { class: "grid-table", testid: "lab-table" },
        h("thead", null, h("tr", null, ...["bench", "state", "unit", "stops", "remaining", "waiting for", "last fault", "last word"].map((t) => h("th", null, t)))),
        body,
      ),
    ),
  );
  const show = (lab: Lab) => {
    setText(error, "");
    setText(note, lab.error || `${lab.benches.length} benches in the lab database; each reports every second`);
    fill(body, lab.benches.map(benchRow));
  };
  const load = () =>
    client.getLab({}, { signal }).then(show, (e) => {
      if (!isAbort(e, signal)) setText(error, errorText(e));
    });
  load();
  const timer = setInterval(load, REFRESH_MS);
  signal.addEventListener("abort", () => clearInterval(timer));
}

// Run view: live state, progress, prompt card, controls, event log and the stop plot of one run.
import { RunState, type Prompt, type Run, type RunEvent, type RunResult, type StopRef } from "../../gen/trical/v1/bench_pb";
import { actionButton } from "../access";
import { client, errorText, isAbort } from "../api";
import { fill, h, perFrame, setText, throttled } from "../dom";
import { eventDetails, eventKind } from "../events";
import { benchSeconds, DASH, dateTime, duration, isTerminal, seconds, stateName, stopKey, stopText, timeOfDay, trimNum } from "../format";
import { mountingDrawing, turnDial } from "../mounting";
import { drawPlot, plotElement, type Series } from "../plot";
import type { Route } from "../router";
import { RunFollower } from "../runstream";
import { promptActions } from "../prompts";
import { approachCard } from "./approach";

export function runView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const runId = route.arg;
  const error = h("p", { class: "error", testid: "run-error", role: "alert" });
  if (!runId) {
    root.append(h("h1", null, "Run"), error, h("p", null, "No run opened: pick one in ", h("a", { href: "#/runs" }, "Runs"), " or start one."));
    return;
  }
  const cell = (testid: string) => h("span", { testid, class: "mono" }, DASH);
  const idEl = h("span", { testid: "run-id", class: "mono" }, runId);
  const stateEl = h("span", { testid: "run-state", class: "state" }, DASH);
  const stopsEl = cell("run-stops");
  const etaEl = cell("run-eta");
  const mountingEl = cell("run-mounting");
  const passEl = cell("run-pass");
  const positionEl = cell("run-position");
  const settlingEl = cell("run-settling");
  const meta = h("p", { class: "meta", testid: "run-meta" });
  const banner = h("div", { testid: "run-banner", class: "banner", role: "status", hidden: true });
  const resultLink = h("a", { testid: "run-result-link", href: `#/result/${encodeURIComponent(runId)}`, class: "button-link", hidden: true }, "Result");
  const resultSummary = h("span", { class: "result-summary", testid: "run-result-summary" });
  const sweepLink = h("a", { href: `#/sweep/${encodeURIComponent(runId)}`, testid: "run-sweep-link", hidden: true }, "temperature sweep");
  const log = h("ol", { testid: "event-log", class: "event-log" });
  const logWrap = h("div", { class: "log-wrap" }, log);
  const plot = plotElement({ testid: "run-plot" });
  const approach = approachCard(signal);

  // Prompt card.
  const promptText = h("p", { testid: "prompt-text", class: "prompt-text" });
  const promptDrawing = h("div", { class: "prompt-drawing" });
  const promptReason = h("input", { type: "text", testid: "prompt-reason", placeholder: "why keep it (required)", maxlength: 4096, hidden: true });
  let openPrompt: Prompt | null = null;
  const answer = (accept: boolean) => {
    if (!openPrompt) return;
    const promptId = openPrompt.promptId;
    const note = promptReason.value.trim();
    if (!accept && promptActions(openPrompt).needsReason && !note) {
      setText(error, "reason: keeping the stop needs a reason");
      promptReason.focus();
      return;
    }
    acceptBtn.enable(false);
    cancelBtn.enable(false);
    client.respondPrompt({ runId, promptId, accept, note }, { signal }).then(
      (r) => {
        setText(error, "");
        showRun(r);
      },
      (e) => {
        if (isAbort(e, signal)) return;
        setText(error, errorText(e));
        acceptBtn.enable(true);
        cancelBtn.enable(true);
      },
    );
  };
  const acceptBtn = actionButton("Accept", "prompt-accept", route.query, () => answer(true), { class: "act primary" });
  const cancelBtn = actionButton("Cancel run", "prompt-cancel", route.query, () => answer(false), { class: "act danger" });
  const promptCard = h(
    "section",
    { testid: "prompt-card", class: "card prompt-card", hidden: true, role: "alertdialog", "aria-label": "operator prompt" },
    h("h2", null, "Operator action needed"),
    promptText,
    promptDrawing,
    h("div", { class: "actions" }, promptReason, acceptBtn.wrap, cancelBtn.wrap),
  );
  const showPrompt = (p: Prompt | null) => {
    openPrompt = p;
    if (!p) {
      promptCard.hidden = true;
      return;
    }
    promptCard.hidden = false;
    promptCard.setAttribute("data-prompt-id", p.promptId);
    promptCard.setAttribute("data-kind", p.kind);
    setText(promptText, p.text);
    const actions = promptActions(p);
    setText(acceptBtn.button, actions.accept);
    setText(cancelBtn.button, actions.cancel);
    if (promptCard.getAttribute("data-shown") !== p.promptId) promptReason.value = "";
    promptCard.setAttribute("data-shown", p.promptId);
    promptReason.hidden = !actions.needsReason;
    if (p.kind === "turn") {
      fill(promptDrawing, h("p", { class: "big", testid: "prompt-target" }, `target ${trimNum(p.targetDeg)}°`), turnDial(p.targetDeg));
    } else if (p.mounting) {
      fill(promptDrawing, mountingDrawing(p.mounting));
    } else {
      fill(promptDrawing);
    }
    acceptBtn.enable(true);
    cancelBtn.enable(true);
  };

  // Controls.
  const immediate = h("input", { type: "checkbox", testid: "pause-immediate" });
  const abortReason = h("input", { type: "text", testid: "abort-reason", placeholder: "reason (required)", maxlength: 4096 });
  const act = (p: Promise<Run>) =>
    p.then(
      (r) => {
        setText(error, "");
        showRun(r);
      },
      (e) => {
        if (!isAbort(e, signal)) setText(error, errorText(e));
      },
    );
  const pauseBtn = actionButton("Pause", "run-pause", route.query, () => act(client.pauseRun({ runId, immediate: immediate.checked }, { signal })));
  const resumeBtn = actionButton("Resume", "run-resume", route.query, () => act(client.resumeRun({ runId }, { signal })));
  const abortBtn = actionButton("Abort", "run-abort", route.query, () => {
    const reason = abortReason.value.trim();
    if (!reason) {
      setText(error, "reason: an abort needs a reason");
      abortReason.focus();
      return;
    }
    act(client.abortRun({ runId, reason }, { signal }));
  }, { class: "act danger" });

  const controls = h(
    "section",
    { class: "card controls" },
    h("div", { class: "actions" }, pauseBtn.wrap, h("label", { class: "check" }, immediate, "at once"), resumeBtn.wrap),
    h("div", { class: "actions" }, abortReason, abortBtn.wrap),
  );

  root.append(
    h("h1", null, "Run ", idEl, " ", stateEl),
    meta,
    h(
      "dl",
      { class: "facts progress" },
      h("dt", null, "stops"), h("dd", null, stopsEl),
      h("dt", null, "remaining"), h("dd", null, etaEl),
      h("dt", null, "mounting"), h("dd", null, mountingEl),
      h("dt", null, "pass"), h("dd", null, passEl),
      h("dt", null, "position"), h("dd", null, positionEl),
      h("dt", null, "settling"), h("dd", null, settlingEl),
    ),
    banner,
    error,
    promptCard,
    controls,
    h("p", { class: "links" }, resultLink, " ", resultSummary, " ", sweepLink),
    approach.el,
    h("section", { class: "card" }, h("h2", null, "Mean output per recorded stop"), plot),
    h("section", { class: "card" }, h("h2", null, "Events"), logWrap),
  );

  // State of the page.
  let run: Run | null = null;
  let state = RunState.UNSPECIFIED;
  let stopsTotal = 0;
  let etaS = 0;
  const recorded = new Set<string>();
  let stopsDoneRun = 0;
  const points: number[][] = [];
  let resultFetched = false;
  // Adaptive settling, per recorded stop (a stop measured again counts once: its last record).
  const settleS = new Map<string, number>();
  const unsettled = new Set<string>();

  const setBanner = (kind: string, text: string) => {
    banner.hidden = false;
    banner.className = `banner banner-${kind}`;
    setText(banner, text);
  };

  const renderHeader = () => {
    setText(stateEl, state === RunState.UNSPECIFIED ? DASH : stateName(state));
    stateEl.className = `state state-${stateName(state)}`;
    setText(stopsEl, `${Math.max(stopsDoneRun, recorded.size)} / ${stopsTotal}`);
    setText(etaEl, isTerminal(state) ? DASH : duration(benchSeconds(etaS)));
    const terminal = isTerminal(state);
    pauseBtn.enable(state === RunState.RUNNING || state === RunState.AWAITING_OPERATOR);
    resumeBtn.enable(state === RunState.PAUSED || state === RunState.SUSPENDED);
    abortBtn.enable(!terminal && state !== RunState.UNSPECIFIED);
    controls.classList.toggle("ended", terminal);
  };
  // "54 stops, longest 182 s, all settled" or "..., 1 NOT settled: M1 pass 1 pos 1 phi 0°".
  const renderSettling = () => {
    if (settleS.size === 0) return;
    const longest = Math.max(...settleS.values());
    const notSettled = [...unsettled];
    setText(
      settlingEl,
      `${settleS.size} stops, longest ${seconds(benchSeconds(longest))}, ${notSettled.length ? `${notSettled.length} NOT settled: ${notSettled.join("; ")}` : "all settled"}`,
    );
    settlingEl.classList.toggle("warn", notSettled.length > 0);
  };
  const showCurrent = (st: StopRef | undefined) => {
    if (!st || !st.mounting) return;
    setText(mountingEl, st.mounting);
    setText(passEl, String(st.pass));
    setText(positionEl, stopText(st));
  };

  // The plot is redrawn at most once a second: with many pages open on one machine, a full SVG
  // per stop costs more than the event lines that must reach the screen first.
  const redrawPlot = throttled(() => {
    if (signal.aborted) return;
    const series: Series[] = ["x", "y", "z"].map((axis, i) => ({
      name: `U${axis} (V)`,
      cls: `s-${axis}`,
      dots: true,
      points: points.map((u, n) => ({ x: n + 1, y: u[i], title: `stop ${n + 1}: U${axis} = ${u[i]} V` })).filter((p) => p.y !== undefined),
    }));
    drawPlot(plot, { xLabel: "recorded stop", yLabel: "mean U (V)", empty: "no stop recorded yet" }, series);
  }, 1000);
  redrawPlot();

  const fetchResult = () => {
    resultFetched = true;
    client.getResult({ runId }, { signal }).then(
      (r: RunResult) => {
        resultLink.hidden = false;
        const g = r.gravityCheck;
        setText(resultSummary, `${r.solver}${g ? `, gravity check ${g.pass ? "pass" : "FAIL"}` : ""}${r.certificateId ? `, certificate ${r.certificateId}` : ""}`);
      },
      (e) => {
        if (!isAbort(e, signal)) setText(error, errorText(e));
      },
    );
  };

  const showRun = (r: Run) => {
    run = r;
    state = r.state;
    stopsTotal = r.stopsTotal;
    stopsDoneRun = r.stopsDone;
    etaS = r.etaS;
    setText(meta, `unit ${r.unitSerial} · plan ${r.plan} · solver ${r.solver || "default"} · operator ${r.operator} · created ${dateTime(r.createdUtc)}${r.benchId ? ` · bench ${r.benchId}` : ""}`);
    showCurrent(r.current);
    sweepLink.hidden = r.setPointsC.length === 0;
    if (r.state === RunState.AWAITING_OPERATOR && r.prompt) showPrompt(r.prompt);
    else if (r.state !== RunState.AWAITING_OPERATOR) showPrompt(null);
    if ((r.state === RunState.SUSPENDED || r.state === RunState.FAILED) && r.lastFault) setBanner("fault", `${stateName(r.state)}: ${r.lastFault}`);
    if (r.state === RunState.COMPLETED && !resultFetched) fetchResult();
    renderHeader();
  };

  let refreshing = false;
  let refreshAgain = false;
  const refresh = () => {
    if (refreshing) {
      refreshAgain = true;
      return;
    }
    refreshing = true;
    client.getRun({ runId }, { signal }).then(
      (r) => {
        refreshing = false;
        showRun(r);
        if (refreshAgain) {
          refreshAgain = false;
          refresh();
        }
      },
      () => {
        refreshing = false;
      },
    );
  };

  // The log follows new events while it is scrolled to its end.
  let followLog = true;
  logWrap.addEventListener("scroll", () => {
    followLog = logWrap.scrollTop + logWrap.clientHeight >= logWrap.scrollHeight - 8;
  });
  const scrollLog = perFrame(() => {
    if (followLog) logWrap.scrollTop = logWrap.scrollHeight;
  });
  const onEvent = (ev: RunEvent) => {
    const kind = eventKind(ev);
    log.appendChild(
      h(
        "li",
        {
          "data-seq": String(ev.seq),
          "data-time-utc": ev.timeUtc,
          "data-kind": ev.kind.case ?? "",
          class: `ev ev-${ev.kind.case ?? "none"}`,
          ...(ev.kind.case === "stopRecorded" && ev.kind.value.settling
            ? { "data-settle-s": String(ev.kind.value.settling.settleS), "data-settled": String(ev.kind.value.settling.settled) }
            : {}),
        },
        h("span", { class: "ev-time mono" }, timeOfDay(ev.timeUtc)),
        " ",
        h("span", { class: "ev-kind" }, kind),
        " ",
        h("span", { class: "ev-details" }, eventDetails(ev)),
      ),
    );
    scrollLog();
    const k = ev.kind;
    switch (k.case) {
      case "stateChanged":
        state = k.value;
        if (state !== RunState.AWAITING_OPERATOR) showPrompt(null);
        if (state === RunState.SUSPENDED) setBanner("fault", `SUSPENDED${run?.lastFault ? `: ${run.lastFault}` : ""}`);
        if (state === RunState.FAILED) setBanner("fault", `FAILED${run?.lastFault ? `: ${run.lastFault}` : ""}`);
        if (state === RunState.COMPLETED && !resultFetched) fetchResult();
        renderHeader();
        // The event carries the state; the run's fault text and final counts come with GetRun.
        // Not on the turn prompts' RUNNING <-> AWAITING_OPERATOR: twice a stop, for every page.
        if (state !== RunState.RUNNING && state !== RunState.AWAITING_OPERATOR) refresh();
        break;
      case "stopStarted":
        showCurrent(k.value);
        break;
      case "stopRecorded":
        recorded.add(stopKey(k.value.stop));
        if (k.value.settling) {
          const label = stopText(k.value.stop);
          settleS.set(stopKey(k.value.stop), k.value.settling.settleS);
          if (k.value.settling.settled) unsettled.delete(label);
          else unsettled.add(label);
          renderSettling();
        }
        points.push(k.value.uV.slice());
        if (k.value.runEtaS > 0) etaS = k.value.runEtaS;
        showCurrent(k.value.stop);
        renderHeader();
        redrawPlot();
        break;
      case "prompt":
        showPrompt(k.value);
        break;
      case "promptAnswered":
        showPrompt(null);
        break;
      case "fault":
        setBanner("fault", `fault: ${k.value}`);
        break;
      case "recovered":
        setBanner("recovered", `recovered: ${k.value}`);
        break;
      case "warning":
        setBanner("warning", `warning: ${k.value}`);
        break;
      case "resultReady":
        fetchResult();
        break;
      case "approved":
        setBanner("recovered", `approved: ${k.value}`);
        fetchResult();
        break;
    }
  };

  const follower = new RunFollower(runId, signal, {
    run: showRun,
    event: onEvent,
    error: (t) => setText(error, t),
    approach: approach.onApproach,
  });
  follower.follow();
  // An ended run still gets events (approved, result_ready of a re-solve): look for them now and then.
  const poll = setInterval(() => {
    if (isTerminal(state)) follower.follow();
  }, 5000);
  signal.addEventListener("abort", () => clearInterval(poll));
  const onVisible = () => {
    if (document.visibilityState === "visible") follower.follow();
  };
  document.addEventListener("visibilitychange", onVisible);
  window.addEventListener("focus", onVisible);
  signal.addEventListener("abort", () => {
    document.removeEventListener("visibilitychange", onVisible);
    window.removeEventListener("focus", onVisible);
  });
}

// The attention bar, on every view: what the bench's active run waits for (its prompt, the
// mounting drawing on demand, Accept / Cancel as the run view has them) or what stopped it (a
// fault, a suspension), the tab's title ("Waiting: mount M2 - trical"), and a browser
// notification when the user allowed them. Hidden on the run's own view, which shows the same.
import { RunState, type Prompt, type Run } from "../gen/trical/v1/bench_pb";
import { actionButton } from "./access";
import { client, errorText, isAbort } from "./api";
import { fill, h, setText, sleep } from "./dom";
import { stateName, trimNum } from "./format";
import { mountingDrawing, turnDial } from "./mounting";
import { promptActions } from "./prompts";
import { currentRoute } from "./router";

/** How often the bench is asked for its active run, ms (a prompt shows within a second). */
const POLL_MS = 400;
const TITLE = "trical";

/** A prompt in a few words, for the tab's title. */
export function promptTitle(p: Prompt): string {
  if (p.kind === "turn") return `turn to ${trimNum(p.targetDeg)}°`;
  if (p.kind === "remeasure") return "measure a stop again?";
  if (p.mounting) return `${p.kind === "wrong_mounting" ? "remount" : "mount"} ${p.mounting}`;
  return p.text;
}

/** Starts the bar in `bar`; it follows the bench for the page's life. */
export function startAttention(bar: HTMLElement): void {
  const text = h("span", { class: "attention-text", testid: "attention-text" });
  const drawing = h("div", { class: "prompt-drawing", testid: "attention-drawing", hidden: true });
  const openRun = h("a", { testid: "attention-run", class: "attention-link" }, "open the run");
  const reason = h("input", { type: "text", testid: "attention-reason", placeholder: "why keep it (required)", maxlength: 4096, hidden: true });
  let shown: { runId: string; prompt: Prompt | null } = { runId: "", prompt: null };
  const answer = (accept: boolean) => {
    const { runId, prompt } = shown;
    if (!prompt) return;
    const note = reason.value.trim();
    if (!accept && promptActions(prompt).needsReason && !note) {
      setText(text, `${prompt.text} (keeping the stop needs a reason)`);
      reason.focus();
      return;
    }
    accept_.enable(false);
    cancel.enable(false);
    client.respondPrompt({ runId, promptId: prompt.promptId, accept, note }).then(
      () => refresh(),
      (e) => {
        setText(text, `${prompt.text}: ${errorText(e)}`);
        accept_.enable(true);
        cancel.enable(true);
      },
    );
  };
  const query = () => currentRoute().query;
  const accept_ = actionButton("Accept", "attention-accept", query(), () => answer(true), { class: "act primary" });
  const cancel = actionButton("Cancel run", "attention-cancel", query(), () => answer(false), { class: "act danger" });
  const showDrawing = h("button", { type: "button", testid: "attention-show", class: "act" }, "Show");
  showDrawing.addEventListener("click", () => {
    drawing.hidden = !drawing.hidden;
    setText(showDrawing, drawing.hidden ? "Show" : "Hide");
  });
  const actions = h("span", { class: "actions" }, showDrawing, reason, accept_.wrap, cancel.wrap);
  bar.replaceChildren(h("div", { class: "attention-row" }, text, actions, openRun), drawing);
  bar.hidden = true;
  let notifiedPrompt = "";

  const render = (run: Run | null) => {
    const runId = run?.id ?? "";
    const route = currentRoute();
    const onItsView = route.view === "run" && route.arg === runId;
    const prompt = run && run.state === RunState.AWAITING_OPERATOR ? (run.prompt ?? null) : null;
    const stopped = run && (run.state === RunState.SUSPENDED || run.state === RunState.FAILED) && run.lastFault;
    openRun.setAttribute("href", `#/run/${encodeURIComponent(runId)}`);
    if (prompt) {
      document.title = `Waiting: ${promptTitle(prompt)} - ${TITLE}`;
      if (shown.prompt?.promptId !== prompt.promptId) {
        bar.className = "attention attention-prompt";
        setText(text, `Waiting: ${prompt.text}`);
        drawing.hidden = true;
        setText(showDrawing, "Show");
        if (prompt.kind === "turn") fill(drawing, turnDial(prompt.targetDeg));
        else if (prompt.mounting) fill(drawing, mountingDrawing(prompt.mounting));
        else fill(drawing);
        showDrawing.hidden = !(prompt.kind === "turn" || prompt.mounting);
        const words = promptActions(prompt);
        setText(accept_.button, words.accept);
        setText(cancel.button, words.cancel);
        reason.hidden = !words.needsReason;
        reason.value = "";
        accept_.enable(true);
        cancel.enable(true);
        actions.hidden = false;
      }
      if (notifiedPrompt !== prompt.promptId && "Notification" in window && Notification.permission === "granted") {
        notifiedPrompt = prompt.promptId;
        try {
          new Notification(`trical: ${promptTitle(prompt)}`, { body: prompt.text, tag: `trical-${runId}` });
        } catch {
          /* notifications unavailable here */
        }
      }
    } else if (stopped && run) {
      document.title = `${stateName(run.state)}: ${run.lastFault} - ${TITLE}`.slice(0, 120);
      bar.className = "attention attention-fault banner-fault";
      setText(text, `${stateName(run.state)}: ${run.lastFault}`);
      actions.hidden = true;
      drawing.hidden = true;
    } else {
      document.title = TITLE;
    }
    shown = { runId, prompt };
    bar.setAttribute("data-kind", prompt ? prompt.kind : stopped ? "fault" : "");
    bar.setAttribute("data-prompt-id", prompt?.promptId ?? "");
    bar.hidden = onItsView || !(prompt || stopped);
    bar.setAttribute("data-run-id", runId);
  };

  // The run followed: the bench's active run, or the one followed last until it is over (a
  // FAILED run stays shown until another run starts).
  let followed = "";
  let latest: Run | null = null;
  const refresh = async () => {
    try {
      const info = await client.getBench({});
      if (info.activeRunId) followed = info.activeRunId;
      if (!followed) {
        latest = null;
      } else {
        const run = await client.getRun({ runId: followed });
        const over = run.state === RunState.COMPLETED || run.state === RunState.ABORTED;
        latest = over ? null : run;
        if (over) followed = "";
      }
      render(latest);
    } catch (e) {
      if (!isAbort(e)) {
        /* the connection indicator says it; the bar keeps what it showed */
      }
    }
  };
  window.addEventListener("hashchange", () => render(latest));
  const loop = async () => {
    const never = new AbortController().signal;
    for (;;) {
      await refresh();
      await sleep(POLL_MS, never);
    }
  };
  loop().catch(() => undefined);
}

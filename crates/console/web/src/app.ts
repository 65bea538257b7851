// The page's frame: top bar (title, daemon, connection, role, nav), the token dialog, and routing.
import { Code } from "@connectrpc/connect";
import type { BenchInfo } from "../gen/trical/v1/bench_pb";
import { setRole } from "./access";
import { clearToken, client, errorCode, errorText, getToken, isAbort, setToken } from "./api";
import { startAttention } from "./attention";
import { bindConnection } from "./conn";
import { h, setText, sleep } from "./dom";
import { setTimeScale, simulatedClock } from "./format";
import { startRouter, type Route, type View } from "./router";
import { benchView } from "./views/bench";
import { compareView } from "./views/compare";
import { labView } from "./views/lab";
import { historyView } from "./views/history";
import { resultView } from "./views/result";
import { runView } from "./views/run";
import { runsView } from "./views/runs";
import { startView } from "./views/start";
import { sweepView } from "./views/sweep";

const LAST_RUN_KEY = "trical.lastRun";
let activeRunId = "";

/** Remembers the run last opened, for the Run and Sweep links. */
export function rememberRun(id: string): void {
  try {
    sessionStorage.setItem(LAST_RUN_KEY, id);
  } catch {
    /* no storage */
  }
  updateNav();
}

function lastRun(): string {
  if (activeRunId) return activeRunId;
  try {
    return sessionStorage.getItem(LAST_RUN_KEY) ?? "";
  } catch {
    return "";
  }
}

const NAV: [string, string, string][] = [
  ["bench", "Bench", "#/bench"],
  ["start", "Start", "#/start"],
  ["runs", "Runs", "#/runs"],
  ["run", "Run", "#/run/"],
  ["history", "History", "#/history"],
  ["compare", "Compare", "#/compare"],
  ["sweep", "Sweep", "#/sweep/"],
  ["lab", "Lab", "#/lab"],
];

const navLinks = new Map<string, HTMLAnchorElement>();
const daemonEl = h("span", { class: "daemon", testid: "daemon" });
const roleEl = h("span", { class: "role", testid: "role" });
const connEl = h("span", { class: "conn", testid: "connection", "aria-live": "polite" }, "offline");
const clockEl = h("span", { class: "clock-note", testid: "clock-note", hidden: true });
const logoutBtn = h("button", { type: "button", testid: "logout", class: "logout", hidden: true }, "Log out");

function updateNav(route?: Route): void {
  const id = lastRun();
  navLinks.get("run")!.href = `#/run/${encodeURIComponent(id)}`;
  navLinks.get("sweep")!.href = `#/sweep/${encodeURIComponent(id)}`;
  if (route) {
    for (const [name, a] of navLinks) a.classList.toggle("current", name === route.view || (name === "runs" && route.view === "result"));
  }
}

function showInfo(info: BenchInfo): void {
  setRole(info.callerRole);
  setText(roleEl, info.callerRole);
  roleEl.className = `role role-${info.callerRole}`;
  setText(daemonEl, `tricald ${info.daemonVersion} · ${info.standKind} stand`);
  logoutBtn.hidden = !(info.tokensRequired || getToken());
  activeRunId = info.activeRunId;
  // Said once, for every duration on every view.
  setTimeScale(info.timeScale);
  clockEl.hidden = !simulatedClock();
  setText(clockEl, simulatedClock() ? `simulated bench: durations in simulated seconds (time scale ${info.timeScale})` : "");
  updateNav();
}

/** Asks for a token until getBench accepts one; resolves with the bench. */
function tokenDialog(firstError: string): Promise<BenchInfo> {
  return new Promise((resolve) => {
    const input = h("input", { type: "password", testid: "token-input", autocomplete: "current-password", required: true, id: "token-input" });
    const error = h("p", { class: "error", testid: "token-error", role: "alert" }, firstError);
    const submit = h("button", { type: "submit", testid: "token-submit", class: "primary" }, "Connect");
    const form = h(
      "form",
      { class: "dialog-box" },
      h("h2", null, "Token needed"),
      h("p", null, "This bench needs an access token (operator or viewer). It is kept for this browser tab only."),
      h("label", { for: "token-input" }, "Token"),
      input,
      error,
      submit,
    );
    const overlay = h("div", { class: "dialog", testid: "token-dialog", role: "dialog", "aria-modal": "true" }, form);
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      const token = input.value.trim();
      if (!token) {
        setText(error, "enter a token");
        return;
      }
      submit.disabled = true;
      setToken(token);
      client.getBench({}).then(
        (info) => {
          overlay.remove();
          resolve(info);
        },
        (e) => {
          submit.disabled = false;
          if (errorCode(e) === Code.Unauthenticated) clearToken();
          setText(error, errorText(e));
          input.select();
        },
      );
    });
    document.body.appendChild(overlay);
    input.focus();
  });
}

/** getBench at load: UNAUTHENTICATED opens the token dialog; an unreachable daemon is retried. */
async function connect(errorSink: (t: string) => void): Promise<BenchInfo> {
  const never = new AbortController().signal;
  let delay = 250;
  for (;;) {
    try {
      return await client.getBench({});
    } catch (e) {
      if (errorCode(e) === Code.Unauthenticated) {
        const had = getToken();
        clearToken();
        return tokenDialog(had ? errorText(e) : "");
      }
      errorSink(errorText(e));
      await sleep(delay, never);
      delay = Math.min(delay * 2, 2000);
    }
  }
}

async function poll(): Promise<void> {
  const never = new AbortController().signal;
  for (;;) {
    await sleep(10000, never);
    try {
      showInfo(await client.getBench({}));
    } catch (e) {
      if (isAbort(e)) continue;
      /* the views show their own errors; the indicator shows the connection */
    }
  }
}

export async function startApp(): Promise<void> {
  const nav = h("nav", { class: "nav" });
  for (const [name, text, href] of NAV) {
    const a = h("a", { href, testid: `nav-${name}` }, text);
    navLinks.set(name, a);
    nav.appendChild(a);
  }
  logoutBtn.addEventListener("click", () => {
    clearToken();
    location.reload();
  });
  const bar = h(
    "header",
    { class: "topbar" },
    h("span", { class: "title" }, "trical"),
    daemonEl,
    clockEl,
    h("span", { class: "spacer" }),
    connEl,
    roleEl,
    logoutBtn,
    nav,
  );
  const main = h("main", { id: "view" });
  const attention = h("div", { testid: "attention", class: "attention", role: "alert", hidden: true });
  const loading = h("p", { class: "error", testid: "connect-error", role: "alert" });
  document.getElementById("app")!.replaceChildren(bar, attention, main);
  main.appendChild(loading);
  bindConnection(connEl);
  updateNav();

  const info = await connect((t) => setText(loading, `cannot reach the daemon: ${t}`));
  showInfo(info);
  // The landing view is the active run when there is one.
  if ((location.hash === "" || location.hash === "#" || location.hash === "#/") && info.activeRunId) {
    history.replaceState(null, "", `#/run/${encodeURIComponent(info.activeRunId)}`);
  }
  startAttention(attention);
  const views: Record<string, View> = {
    bench: benchView,
    start: startView,
    runs: runsView,
    run: (root, route, signal) => {
      if (route.arg) rememberRun(route.arg);
      runView(root, route, signal);
    },
    result: resultView,
    history: historyView,
    compare: compareView,
    sweep: sweepView,
    lab: labView,
  };
  startRouter(views, main, "bench", (r) => updateNav(r));
  poll().catch(() => undefined);
}

// The connection indicator: live, reconnecting or offline, from calls' and streams' outcomes.
import { Code, ConnectError } from "@connectrpc/connect";

export type ConnState = "live" | "reconnecting" | "offline";

let el: HTMLElement | null = null;
let state: ConnState = "offline";
let holders = 0;

function show(): void {
  if (!el) return;
  el.textContent = state;
  el.className = `conn conn-${state}`;
}

export function bindConnection(e: HTMLElement): void {
  el = e;
  show();
}

function set(s: ConnState): void {
  state = s;
  show();
}

/** A stream lost its connection and retries: the indicator says reconnecting until it is back. */
export function beginReconnect(): void {
  holders++;
  set("reconnecting");
}

/** The stream that called beginReconnect is back (or gave up with `ok` false). */
export function endReconnect(ok = true): void {
  holders = Math.max(0, holders - 1);
  if (holders === 0) set(ok ? "live" : "offline");
}

export function callSucceeded(): void {
  if (holders === 0) set("live");
}

export function callFailed(e: unknown): void {
  const c = ConnectError.from(e).code;
  if (c === Code.Canceled) return;
  if (holders === 0 && (c === Code.Unavailable || c === Code.Unknown)) set("offline");
}

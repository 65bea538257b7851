// Text formatting of the API's values: states, durations, numbers with units, stops, times.
import { RunState, type StopRef, type StopSettling } from "../gen/trical/v1/bench_pb";

export const DASH = "–";

/** The RunState name without its prefix: RUNNING, COMPLETED, ... */
export function stateName(s: RunState): string {
  return RunState[s] ?? String(s);
}

export function isTerminal(s: RunState): boolean {
  return s === RunState.COMPLETED || s === RunState.ABORTED || s === RunState.FAILED;
}

/** h:mm:ss; "–" for 0, negative or not finite. */
export function duration(sec: number): string {
  if (!Number.isFinite(sec) || sec <= 0) return DASH;
  const t = Math.round(sec);
  const hh = Math.floor(t / 3600);
  const mm = Math.floor((t % 3600) / 60);
  const ss = t % 60;
  return `${hh}:${String(mm).padStart(2, "0")}:${String(ss).padStart(2, "0")}`;
}

/** Fixed decimals; "–" when absent or NaN. */
export function fixed(v: number | undefined | null, digits: number): string {
  return v === undefined || v === null || !Number.isFinite(v) ? DASH : v.toFixed(digits);
}

/** Significant digits, switching to exponent form for very small or large magnitudes. */
export function sig(v: number | undefined | null, digits = 7): string {
  if (v === undefined || v === null || !Number.isFinite(v)) return DASH;
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (a < 1e-4 || a >= 1e6) return v.toExponential(digits - 1);
  return v.toPrecision(digits);
}

/** "M1 pass 2 pos 3 phi 90°" (and the set point when there is one). */
/** A stop's identity as the page keys it: mounting/pass/position/set point. */
export function stopKey(st: StopRef | undefined): string {
  return st ? `${st.mounting}/${st.pass}/${st.position}/${st.setPointC ?? ""}` : "";
}

export function stopText(st: StopRef | undefined): string {
  if (!st || !st.mounting) return DASH;
  let t = `${st.mounting} pass ${st.pass} pos ${st.position} phi ${trimNum(st.phiDeg)}°`;
  if (st.setPointC !== undefined) t += ` at ${trimNum(st.setPointC)} °C`;
  return t;
}

export function trimNum(v: number): string {
  return Number.isFinite(v) ? String(Math.round(v * 1e6) / 1e6) : DASH;
}

/** The time of day of an RFC 3339 text (UTC, as the daemon writes it). */
export function timeOfDay(utc: string): string {
  const m = /T(\d\d:\d\d:\d\d(?:\.\d{1,3})?)/.exec(utc);
  return m ? m[1] : utc;
}

/** "2024-05-01 12:00:00 UTC" from RFC 3339. */
export function dateTime(utc: string): string {
  if (!utc) return DASH;
  const m = /^(\d{4}-\d\d-\d\d)T(\d\d:\d\d:\d\d)/.exec(utc);
  return m ? `${m[1]} ${m[2]}` : utc;
}

export function megabytes(bytes: bigint): string {
  return bytes === 0n ? DASH : `${(Number(bytes) / 1e6).toFixed(0)} MB`;
}

/** Seconds to three significant digits ("0.0912 s", "41.5 s", "182 s"); "–" when not finite. */
export function seconds(sec: number): string {
  if (!Number.isFinite(sec)) return DASH;
  return `${sec >= 100 ? Math.round(sec) : Number(sec.toPrecision(3))} s`;
}

/** A stop's adaptive settling in the bench's own time: "settled in 41.5 s", or "NOT settled in 300 s". */
export function settlingText(s: StopSettling): string {
  return `${s.settled ? "settled" : "NOT settled"} in ${seconds(benchSeconds(s.settleS))}`;
}

let timeScale = 1;

/** The daemon's BenchInfo.time_scale: wall seconds per second of the bench (0: an older daemon, 1). */
export function setTimeScale(scale: number): void {
  timeScale = Number.isFinite(scale) && scale > 0 ? scale : 1;
}

/** Whether the bench runs on a simulated clock (its durations are shown in simulated seconds). */
export function simulatedClock(): boolean {
  return timeScale !== 1;
}

/** A duration the API gives (wall seconds) in the bench's own seconds. */
export function benchSeconds(wallS: number): number {
  return wallS / timeScale;
}

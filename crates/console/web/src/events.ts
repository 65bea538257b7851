// One run event as a readable line: its kind and details.
import type { RunEvent } from "../gen/trical/v1/bench_pb";
import { fixed, settlingText, stateName, stopText, trimNum } from "./format";

export function eventKind(ev: RunEvent): string {
  switch (ev.kind.case) {
    case "stateChanged": return "state";
    case "stopStarted": return "stop started";
    case "stopRecorded": return "stop recorded";
    case "prompt": return "prompt";
    case "promptAnswered": return "prompt answered";
    case "fault": return "fault";
    case "recovered": return "recovered";
    case "warning": return "warning";
    case "soak": return "soak";
    case "approved": return "approved";
    case "resultReady": return "result ready";
    default: return "event";
  }
}

export function eventDetails(ev: RunEvent): string {
  const k = ev.kind;
  switch (k.case) {
    case "stateChanged":
      return stateName(k.value);
    case "stopStarted":
      return stopText(k.value);
    case "stopRecorded": {
      const r = k.value;
      const u = r.uV.map((v) => `${fixed(v, 6)} V`).join(", ");
      let t = `${stopText(r.stop)} · phi read ${fixed(r.phiReadDeg, 4)}° · u_v ${u} · n ${r.nSamples}`;
      if (Number.isFinite(r.temperatureC) && r.temperatureC !== 0) t += ` · ${fixed(r.temperatureC, 2)} °C`;
      if (r.settling) t += ` · ${settlingText(r.settling)}`;
      return t;
    }
    case "prompt": {
      const p = k.value;
      const what = p.kind === "turn" ? `turn to ${trimNum(p.targetDeg)}°` : p.mounting ? `${p.kind} ${p.mounting}` : p.kind;
      return `${what}: ${p.text}`;
    }
    case undefined:
      return "";
    default:
      return String(k.value);
  }
}

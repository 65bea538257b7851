// Follows one run: getRun, then watchRun after the last seq seen, each event exactly once, reconnecting.
import { Code, ConnectError } from "@connectrpc/connect";
import { RunState, type Run, type RunEvent, type StopApproach } from "../gen/trical/v1/bench_pb";
import { client, errorText, isAbort } from "./api";
import { beginReconnect, endReconnect } from "./conn";
import { sleep } from "./dom";
import { isTerminal } from "./format";

export interface RunHandlers {
  run(run: Run): void;
  event(ev: RunEvent): void;
  error(text: string): void;
  /** The live approach of the stop being taken (asked for when given): seq 0, never replayed. */
  approach?(a: StopApproach): void;
}

/** Permanent refusals: retrying does not help. */
const PERMANENT = new Set([Code.NotFound, Code.InvalidArgument, Code.PermissionDenied, Code.Unauthenticated]);

export class RunFollower {
  lastSeq = 0n;
  private state = RunState.UNSPECIFIED;
  private active = false;
  private again = false;

  constructor(
    private runId: string,
    private signal: AbortSignal,
    private on: RunHandlers,
  ) {}

  /** Starts following (again, after the run ended: reads the events after the last seq). */
  follow(): void {
    if (this.active) {
      this.again = true;
      return;
    }
    this.active = true;
    this.loop().catch(() => undefined);
  }

  private async loop(): Promise<void> {
    const signal = this.signal;
    let delay = 250;
    let reconnecting = false;
    try {
      while (!signal.aborted) {
        let runState = RunState.UNSPECIFIED;
        try {
          const run = await client.getRun({ runId: this.runId }, { signal });
          runState = run.state;
          this.state = run.state;
          this.on.run(run);
          if (reconnecting) {
            reconnecting = false;
            endReconnect();
          }
          delay = 250;
          const approach = this.on.approach !== undefined;
          for await (const ev of client.watchRun({ runId: this.runId, afterSeq: this.lastSeq, approach }, { signal })) {
            if (ev.kind.case === "stopApproach") {
              this.on.approach?.(ev.kind.value);
              continue;
            }
            if (ev.seq <= this.lastSeq) continue;
            this.lastSeq = ev.seq;
            if (ev.kind.case === "stateChanged") this.state = ev.kind.value;
            this.on.event(ev);
          }
          if (signal.aborted) return;
          if (isTerminal(this.state) || isTerminal(runState)) {
            if (this.again) {
              this.again = false;
              continue;
            }
            return;
          }
        } catch (e) {
          if (isAbort(e, signal)) return;
          if (PERMANENT.has(ConnectError.from(e).code)) {
            this.on.error(errorText(e));
            return;
          }
        }
        if (!reconnecting) {
          reconnecting = true;
          beginReconnect();
        }
        await sleep(delay, signal);
        delay = Math.min(delay * 2, 2000);
      }
    } finally {
      if (reconnecting) endReconnect(!signal.aborted);
      this.active = false;
    }
  }
}

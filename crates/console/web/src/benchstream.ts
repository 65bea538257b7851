// Live bench samples from watchBench, reconnecting with backoff (250 ms doubling to 2 s).
import type { BenchSample } from "../gen/trical/v1/bench_pb";
import { client, errorText, isAbort, isTransient } from "./api";
import { beginReconnect, endReconnect } from "./conn";
import { sleep } from "./dom";

/** Calls `onSample` for each sample until `signal` aborts; `onError` gets refusals (not retried). */
export async function watchBench(
  rateHz: number,
  signal: AbortSignal,
  onSample: (s: BenchSample) => void,
  onError: (text: string) => void,
): Promise<void> {
  let delay = 250;
  let reconnecting = false;
  try {
    while (!signal.aborted) {
      try {
        for await (const sample of client.watchBench({ rateHz }, { signal })) {
          if (reconnecting) {
            reconnecting = false;
            endReconnect();
          }
          delay = 250;
          onSample(sample);
        }
      } catch (e) {
        if (isAbort(e, signal)) return;
        if (!isTransient(e)) {
          onError(errorText(e));
          return;
        }
      }
      if (signal.aborted) return;
      if (!reconnecting) {
        reconnecting = true;
        beginReconnect();
      }
      await sleep(delay, signal);
      delay = Math.min(delay * 2, 2000);
    }
  } finally {
    if (reconnecting) endReconnect(!signal.aborted);
  }
}

// What a prompt's two buttons do, in words: the pass check's `remeasure` prompt measures a
// stop again (Accept) or keeps it with a reason (Cancel); every other prompt's Cancel cancels
// the run. The run view and the attention bar both use it.
import type { Prompt } from "../gen/trical/v1/bench_pb";

/** The buttons' labels for `p`, and whether its Cancel needs a reason (sent as the note). */
export function promptActions(p: Prompt): { accept: string; cancel: string; needsReason: boolean } {
  if (p.kind === "remeasure") return { accept: "Measure again", cancel: "Keep it", needsReason: true };
  return { accept: "Accept", cancel: "Cancel run", needsReason: false };
}

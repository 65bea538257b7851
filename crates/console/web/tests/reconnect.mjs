// The run view open while the daemon is killed and restarted: it must reconnect and show every
// event exactly once. Opens #/run/$RUN_ID, records the connection states it shows, and waits
// for COMPLETED (the test kills and restarts the daemon meanwhile). Env: CONSOLE_URL, RUN_ID,
// READY_FILE (written once the page shows events live, so the test may kill the daemon).
import { writeFileSync } from "node:fs";
import { main, need, openWatchedPage, report, shownSeqs } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const runId = need("RUN_ID");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { timeoutMs: 180_000 });
  await page.goto(`${url}#/run/${encodeURIComponent(runId)}`);
  await page.locator('[data-testid="event-log"] > li').first().waitFor();
  writeFileSync(need("READY_FILE"), "ready\n");

  const states = [];
  const state = page.locator('[data-testid="run-state"]');
  const connection = page.locator('[data-testid="connection"]');
  for (;;) {
    const c = (await connection.textContent()).trim();
    if (states[states.length - 1] !== c) states.push(c);
    const s = (await state.textContent()).trim();
    if (["COMPLETED", "FAILED", "ABORTED"].includes(s)) break;
    await page.waitForTimeout(25);
  }
  const seqs = await shownSeqs(page);
  const stops = (await page.textContent('[data-testid="run-stops"]')).trim();
  await browser.close();
  report({ connectionStates: states, seqs, stops, problems });
});

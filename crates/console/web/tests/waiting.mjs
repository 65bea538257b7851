// A waiting run seen from where the operator is: the page sits on Bench, then on History; a run
// started from the CLI shows its prompt in the attention bar, the tab's title changes, and
// Accept there completes each mounting; a fault injected mid-run shows on the open view.
// Env: CONSOLE_URL, UNIT, READY_FILE (written once the page is on Bench), FAULT_SEEN_FILE
// (written once the bar shows the fault).
import { writeFileSync } from "node:fs";
import { main, need, openWatchedPage, report } from "./lib.mjs";

/** One snapshot of the bar, taken in the page at once. */
const snapshot = (page) =>
  page.evaluate(() => {
    const bar = document.querySelector('[data-testid="attention"]');
    return {
      hidden: !bar || bar.hidden,
      kind: bar?.dataset.kind ?? "",
      id: bar?.dataset.promptId ?? "",
      text: bar?.querySelector('[data-testid="attention-text"]')?.textContent?.trim() ?? "",
      title: document.title,
      at: Date.now(),
      view: location.hash,
    };
  });

/** Clicks Accept in the bar if it still shows prompt `id`. */
const accept = (page, id) =>
  page.evaluate((want) => {
    const bar = document.querySelector('[data-testid="attention"]');
    const button = document.querySelector('[data-testid="attention-accept"]');
    if (!bar || bar.hidden || bar.dataset.promptId !== want || !button || button.disabled) return false;
    button.click();
    return true;
  }, id);

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { timeoutMs: 120_000 });
  await page.goto(`${url}#/bench`);
  await page.locator('[data-testid="bench-instruments"] tr[data-role]').first().waitFor();
  writeFileSync(need("READY_FILE"), "ready\n");

  const mountings = [];
  let fault = null;
  const answered = new Set();
  const deadline = Date.now() + 150_000;
  let faultSeenWritten = false;
  let movedToHistory = false;
  for (;;) {
    if (Date.now() > deadline) throw new Error("the run did not end within 150 s");
    const s = await snapshot(page);
    if (!s.hidden && ["mount", "wrong_mounting", "mount_check"].includes(s.kind) && !answered.has(s.id)) {
      if (await accept(page, s.id)) {
        answered.add(s.id);
        mountings.push(s);
        if (!movedToHistory) {
          // After the first mounting, the operator goes to the unit's history.
          movedToHistory = true;
          await page.goto(`${url}#/history/${encodeURIComponent(need("UNIT"))}`);
        }
      }
      continue;
    }
    if (!s.hidden && s.kind === "fault" && !fault) {
      fault = s;
      writeFileSync(need("FAULT_SEEN_FILE"), "seen\n");
      faultSeenWritten = true;
    }
    // Done: two mountings accepted, and the bar gone with the title back.
    if (mountings.length >= 2 && faultSeenWritten && s.hidden && s.title === "trical") break;
    await page.waitForTimeout(25);
  }
  await browser.close();
  report({ mountings, fault, problems });
});

// The run view of a completed run settled adaptively: each recorded stop's settle time and
// verdict as the page holds them (the log line's data and text), and the run's settling fact.
// Env: CONSOLE_URL, RUN_ID.
import { main, need, openWatchedPage, report } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { contextOptions: { viewport: { width: 1366, height: 900 } } });
  await page.goto(`${url}#/run/${encodeURIComponent(need("RUN_ID"))}`);
  // The run's end is the last event: wait for the log to reach it.
  await page.waitForFunction(() => document.querySelector('[data-testid="run-state"]')?.textContent?.trim() === "COMPLETED");
  await page.waitForFunction(() => document.querySelectorAll('[data-testid="event-log"] > li[data-kind="stopRecorded"]').length >= 54);
  await page.waitForTimeout(300);
  const stops = await page.$$eval('[data-testid="event-log"] > li[data-kind="stopRecorded"]', (items) =>
    items.map((li) => ({
      settleS: li.dataset.settleS === undefined ? null : Number(li.dataset.settleS),
      settled: li.dataset.settled === undefined ? null : li.dataset.settled === "true",
      text: li.querySelector(".ev-details")?.textContent ?? "",
    })),
  );
  const settling = (await page.textContent('[data-testid="run-settling"]')).trim();
  const settlingWarns = await page.$eval('[data-testid="run-settling"]', (el) => el.classList.contains("warn"));
  const clockNote = (await page.textContent('[data-testid="clock-note"]')).trim();
  await browser.close();
  report({ stops, settling, settlingWarns, clockNote, problems });
});

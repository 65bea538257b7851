// The Lab view on one bench's console: every bench of the lab database with its state, run,
// prompt and console link, once each bench named in BENCHES (comma-separated) shows a run.
// Env: CONSOLE_URL, BENCHES.
import { main, need, openWatchedPage, report, shot } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const benches = need("BENCHES").split(",");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { contextOptions: { viewport: { width: 1366, height: 768 } } });
  await page.goto(`${url}#/lab`);
  await page.waitForFunction(
    (names) => names.every((b) => document.querySelector(`[data-testid="lab-benches"] tr[data-bench="${b}"]`)?.dataset.run),
    benches,
    { timeout: 60_000 },
  );
  await shot(page, "lab");
  const rows = await page.$$eval('[data-testid="lab-benches"] tr', (trs) =>
    trs.map((tr) => ({
      bench: tr.dataset.bench,
      state: tr.dataset.state,
      run: tr.dataset.run,
      waiting: tr.classList.contains("waiting"),
      prompt: tr.querySelector('[data-testid="lab-prompt"]')?.textContent ?? "",
      console: tr.querySelector('[data-testid="lab-console-link"]')?.getAttribute("href") ?? "",
      cells: [...tr.querySelectorAll("td")].map((td) => td.textContent),
    })),
  );
  const note = (await page.textContent('[data-testid="lab-note"]')).trim();
  await browser.close();
  report({ rows, note, problems });
});

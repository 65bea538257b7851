// The run view of a SUSPENDED run: its banner, its "remaining" (ETA), and the Bench view's
// disk cell, as the page shows them. Env: CONSOLE_URL, RUN_ID (a run that is suspended now).
import { main, need, openWatchedPage, report } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const runId = need("RUN_ID");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { timeoutMs: 60_000 });
  await page.goto(`${url}#/run/${encodeURIComponent(runId)}`);
  const banner = page.locator('[data-testid="run-banner"]');
  await banner.waitFor({ state: "visible" });
  await page.waitForFunction(
    () => (document.querySelector('[data-testid="run-banner"]')?.textContent ?? "").startsWith("SUSPENDED"),
    null,
    { timeout: 30_000 },
  );
  const bannerText = (await banner.textContent()).trim();
  const bannerClass = await banner.getAttribute("class");
  const eta = (await page.textContent('[data-testid="run-eta"]')).trim();
  const state = (await page.textContent('[data-testid="run-state"]')).trim();
  await page.goto(`${url}#/bench`);
  const disk = page.locator('[data-testid="bench-disk"]');
  await page.waitForFunction(
    () => /\d+ MB \/ \d+ MB/.test(document.querySelector('[data-testid="bench-disk"]')?.textContent ?? ""),
    null,
    { timeout: 30_000 },
  );
  const diskText = (await disk.textContent()).trim();
  await browser.close();
  report({ banner: bannerText, bannerClass, eta, state, disk: diskText, problems });
});

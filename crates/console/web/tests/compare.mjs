// The comparison view and a check standard's control charts show what the daemon judged:
// #/compare/UNIT lists each coefficient's En (data-en, the API's double as JavaScript prints
// it) and the shared sources; #/history/STANDARD draws one control chart per bench and
// coefficient, its out-of-control points marked. Env: CONSOLE_URL, UNIT (two calibrations),
// STANDARD (a check standard with calibrations).
import { main, need, openWatchedPage, report } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems);

  await page.goto(`${url}#/compare/${encodeURIComponent(need("UNIT"))}`);
  await page.locator('[data-testid="compare-table"] tr[data-name]').first().waitFor();
  const en = await page.evaluate(() =>
    Object.fromEntries([...document.querySelectorAll('[data-testid="compare-table"] tr[data-name]')].map((tr) => [tr.dataset.name, Number(tr.dataset.en)])),
  );
  const shared = await page.evaluate(() => [...document.querySelectorAll('[data-testid="compare-shared"] li')].map((li) => li.textContent.trim()));
  const info = (await page.textContent('[data-testid="compare-info"]')).trim();

  await page.goto(`${url}#/history/${encodeURIComponent(need("STANDARD"))}`);
  await page.locator('[data-testid="control-chart"]').first().waitFor();
  const charts = await page.evaluate(() =>
    [...document.querySelectorAll('[data-testid="control-chart"]')].map((svg) => ({
      name: svg.dataset.name,
      bench: svg.dataset.bench,
      points: svg.querySelectorAll('[data-series="calibration"] circle').length,
      marked: svg.querySelectorAll('[data-series="calibration"] circle.mark').length,
    })),
  );
  await browser.close();
  report({ en, shared, info, charts, problems });
});

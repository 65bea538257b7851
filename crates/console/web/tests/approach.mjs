// A run watched while it runs: the run view's "Stop settling" card (each stop's approach per
// channel, the fitted exponential, the verdict) and the Bench view's voltages during the run.
// For every stop the page drew: the most points each channel's plot showed, whether its fitted
// curve was drawn, the verdict's settle time (the daemon's number, data-settle-s) and its text.
// Env: CONSOLE_URL, RUN_ID.
import { main, need, openWatchedPage, report, shot, watchedPage } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { contextOptions: { viewport: { width: 1366, height: 1400 } } });
  // Installed before the page's own script: every redraw of the card is recorded as it happens.
  await page.addInitScript(() => {
    window.__approach = {};
    const watch = () => {
      const card = document.querySelector('[data-testid="approach-card"]');
      if (!card) return false;
      const record = () => {
        const key = card.getAttribute("data-stop");
        if (!key) return;
        const entry = (window.__approach[key] ??= { points: [0, 0, 0], fitted: [false, false, false], settleS: null, settled: null, verdict: "" });
        ["x", "y", "z"].forEach((axis, c) => {
          const plot = card.querySelector(`[data-testid="approach-plot-${axis}"]`);
          const dots = plot.querySelectorAll('g[data-series="readings"] circle').length;
          entry.points[c] = Math.max(entry.points[c], dots);
          if (plot.querySelector('g[data-series="fit"] polyline')) entry.fitted[c] = true;
        });
        const verdict = card.querySelector('[data-testid="approach-verdict"]');
        if (verdict.hasAttribute("data-settle-s")) {
          entry.settleS = Number(verdict.getAttribute("data-settle-s"));
          entry.settled = verdict.getAttribute("data-settled") === "true";
          entry.verdict = verdict.textContent;
        }
      };
      new MutationObserver(record).observe(card, { subtree: true, childList: true, attributes: true, characterData: true });
      return true;
    };
    const poll = setInterval(() => watch() && clearInterval(poll), 20);
  });
  await page.goto(`${url}#/run/${encodeURIComponent(need("RUN_ID"))}`);

  // The Bench view in a second page: its voltages while the run holds the meters.
  const bench = await watchedPage(page.context(), problems, "bench");
  await bench.goto(`${url}#/bench`);
  const benchVoltages = [];
  const sampler = setInterval(() => {
    bench.textContent('[data-testid="bench-voltages"]').then((t) => benchVoltages.push(t.trim()), () => undefined);
  }, 200);

  await page.waitForFunction(() => Object.values(window.__approach).filter((e) => e.settleS !== null).length >= 3, null, { timeout: 120_000 });
  await shot(page, "approach");
  await page.waitForFunction(() => document.querySelector('[data-testid="run-state"]')?.textContent?.trim() === "COMPLETED", null, { timeout: 180_000 });
  clearInterval(sampler);
  const stops = await page.evaluate(() => window.__approach);
  await browser.close();
  report({ stops, benchVoltages, problems });
});

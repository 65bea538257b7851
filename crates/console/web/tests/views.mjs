// Every view of the console opened on a temperature run, with Chromium's console watched: no
// error, no warning, no failed request. Env: CONSOLE_URL, RUN_ID (a completed run with set
// points), UNIT (its unit), SCREENSHOTS (optional).
import { launch, main, need, report, shot, watchedPage } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const runId = encodeURIComponent(need("RUN_ID"));
  const problems = [];
  const failed = [];
  const browser = await launch();
  const seen = {};
  for (const viewport of [{ width: 1366, height: 768 }, { width: 1024, height: 600 }]) {
    const context = await browser.newContext({ viewport });
    const page = await watchedPage(context, problems, `${viewport.width}x${viewport.height}`);
    page.setDefaultTimeout(60_000);
    // A view's live streams are aborted on purpose when the view is left: not a failure.
    page.on("requestfailed", (r) => {
      const streams = /\/trical\.v1\.Bench\/Watch(Run|Bench)$/.test(r.url());
      if (!(streams && r.failure()?.errorText === "net::ERR_ABORTED")) failed.push(`${r.url()}: ${r.failure()?.errorText}`);
    });
    page.on("response", (r) => r.status() >= 400 && failed.push(`${r.url()}: HTTP ${r.status()}`));
    const views = [
      ["bench", "#/bench", '[data-testid="bench-instruments"] tr[data-role]'],
      ["start", "#/start", '[data-testid="start-submit"]'],
      ["runs", "#/runs", `[data-testid="runs-table"] tr[data-run-id]`],
      ["run", `#/run/${runId}`, '[data-testid="event-log"] > li'],
      ["result", `#/result/${runId}`, '[data-testid="coef"]'],
      ["history", `#/history/${encodeURIComponent(need("UNIT"))}`, '[data-testid="history-plot"]'],
      ["sweep", `#/sweep/${runId}`, '[data-testid="sweep-plot"] svg polyline, [data-testid="sweep-plot"] polyline'],
      ["lab", "#/lab", '[data-testid="lab-benches"] tr[data-bench]'],
    ];
    for (const [name, hash, ready] of views) {
      await page.goto(`${url}${hash}`);
      await page.locator(ready).first().waitFor();
      await page.waitForTimeout(400);
      const narrowest = await page.evaluate(() =>
        Math.min(...[...document.querySelectorAll("button")].filter((b) => b.offsetParent).map((b) => b.getBoundingClientRect().height)),
      );
      const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
      // Plots: no tick in computer notation ("1e-7", "0.000000e+0"), no legend on the data.
      const plots = await page.evaluate(() =>
        [...document.querySelectorAll("svg.plot")].map((svg) => {
          const frame = svg.querySelector("rect.frame")?.getBBox();
          const computerTicks = [...svg.querySelectorAll("text.tick")]
            .map((t) => t.textContent ?? "")
            .filter((t) => /\d[eE][+-]?\d/.test(t));
          const onData = [...svg.querySelectorAll(".legend text, .legend line")].filter((el) => {
            const b = el.getBBox();
            return frame && b.y + b.height > frame.y + 0.5 && b.y < frame.y + frame.height;
          }).length;
          return { computerTicks, legendOnData: onData };
        }),
      );
      seen[`${name}@${viewport.width}`] = { narrowest, overflow, plots };
      if (viewport.width === 1366 && name === "sweep") await shot(page, "sweep");
    }
    await context.close();
  }
  await browser.close();
  report({ seen, problems, failed });
});

// The console's benchmark: $PAGES pages (each in its own browser context, as separate
// operators' browsers) open on #/run/$RUN_ID; each records when every event's line appears
// (Date.now(), the machine's clock, the same the Rust side reads). Also the first load's bytes.
// READY_FILE is written once every page shows the run; the script ends when every page shows a
// terminal state. Env: CONSOLE_URL, RUN_ID, PAGES, READY_FILE.
import { writeFileSync } from "node:fs";
import { launch, main, need, report } from "./lib.mjs";

const RECORD = () => {
  window.__seen = {};
  new MutationObserver((records) => {
    const now = Date.now();
    for (const r of records) {
      for (const node of r.addedNodes) {
        const seq = node.dataset?.seq;
        if (seq && !(seq in window.__seen)) window.__seen[seq] = now;
      }
    }
  }).observe(document, { subtree: true, childList: true });
};

main(async () => {
  const url = need("CONSOLE_URL");
  const runId = need("RUN_ID");
  const count = Number(need("PAGES"));
  const browser = await launch();
  const pages = [];
  let firstLoad = null;
  for (let i = 0; i < count; i++) {
    const context = await browser.newContext();
    const page = await context.newPage();
    await page.addInitScript(RECORD);
    const bytes = {};
    if (i === 0) {
      page.on("response", async (r) => {
        const path = new URL(r.url()).pathname;
        if (path.includes("/trical.v1.Bench/Watch")) return;
        try {
          bytes[path] = (await r.body()).length;
        } catch {}
      });
    }
    await page.goto(`${url}#/run/${encodeURIComponent(runId)}`, { waitUntil: "load" });
    await page.locator('[data-testid="event-log"] > li').first().waitFor({ timeout: 60_000 });
    if (i === 0) {
      await page.waitForTimeout(300);
      firstLoad = bytes;
    }
    pages.push(page);
  }
  const readySeq = Math.max(
    ...(await Promise.all(pages.map((p) => p.evaluate(() => Math.max(...Object.keys(window.__seen).map(Number)))))),
  );
  writeFileSync(need("READY_FILE"), `${readySeq}\n`);
  for (const page of pages) {
    await page.waitForFunction(
      () => ["COMPLETED", "FAILED", "ABORTED"].includes(document.querySelector('[data-testid="run-state"]')?.textContent?.trim()),
      null,
      { timeout: 600_000, polling: 1000 },
    );
  }
  const seen = await Promise.all(pages.map((p) => p.evaluate(() => window.__seen)));
  await browser.close();
  report({ readySeq, seen, firstLoad });
});

// A viewer token on the console: asked for on the page, kept in the tab's session storage only;
// the run shown live; every control that acts disabled with its reason; each forced anyway
// (#...?force=1; Resume, off for a waiting run by its state, switched on by hand) refused by the
// daemon with PERMISSION_DENIED on the page: StartRun, RespondPrompt (accept and cancel),
// PauseRun, ResumeRun, AbortRun, Approve and Resolve. Env: CONSOLE_URL,
// TOKEN (the viewer's), RUN_ID (a run waiting at its mounting prompt), DONE_ID (a completed run).
import { main, need, openWatchedPage, report, shownSeqs } from "./lib.mjs";

const ACTIONS = {
  start: ["start-submit"],
  run: ["prompt-accept", "prompt-cancel", "run-pause", "run-resume", "run-abort"],
  result: ["result-approve", "result-resolve"],
};

async function controls(page, ids) {
  const out = {};
  for (const id of ids) {
    const b = page.locator(`[data-testid="${id}"]`);
    out[id] = { disabled: await b.isDisabled(), title: await b.getAttribute("title") };
  }
  return out;
}

main(async () => {
  const url = need("CONSOLE_URL");
  const runId = need("RUN_ID");
  const doneId = need("DONE_ID");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems);
  const urls = [];
  page.on("request", (r) => urls.push(r.url()));

  await page.goto(`${url}#/bench`);
  await page.locator('[data-testid="token-input"]').waitFor();
  await page.fill('[data-testid="token-input"]', "not-a-token");
  await page.click('[data-testid="token-submit"]');
  await page.waitForFunction(() => document.querySelector('[data-testid="token-error"]')?.textContent?.trim());
  const wrongTokenError = (await page.textContent('[data-testid="token-error"]')).trim();
  await page.fill('[data-testid="token-input"]', need("TOKEN"));
  await page.click('[data-testid="token-submit"]');
  await page.waitForFunction(() => document.querySelector('[data-testid="role"]')?.textContent?.trim() === "viewer");
  const storage = await page.evaluate(() => ({
    session: sessionStorage.getItem("trical.token"),
    local: Object.keys(localStorage).length,
    cookie: document.cookie,
  }));

  await page.goto(`${url}#/start`);
  await page.locator('[data-testid="start-submit"]').waitFor();
  const start = await controls(page, ACTIONS.start);

  await page.goto(`${url}#/run/${encodeURIComponent(runId)}`);
  await page.locator('[data-testid="prompt-card"]').waitFor({ state: "visible" });
  const run = await controls(page, ACTIONS.run);
  const liveSeqs = await shownSeqs(page);

  await page.goto(`${url}#/result/${encodeURIComponent(doneId)}`);
  await page.locator('[data-testid="coef"]').first().waitFor();
  const result = await controls(page, ACTIONS.result);

  // Forced: the controls enabled, the daemon says no, the page shows it.
  const refusals = {};
  const errorOf = async (testid) => {
    await page.waitForFunction(
      (t) => document.querySelector(`[data-testid="${t}"]`)?.textContent?.includes("PERMISSION_DENIED"),
      testid,
    );
    return (await page.textContent(`[data-testid="${testid}"]`)).trim();
  };
  await page.goto(`${url}#/start?force=1`);
  await page.fill('[data-testid="start-unit"]', "VIEWER-TRY");
  await page.fill('[data-testid="start-operator"]', "viewer");
  await page.click('[data-testid="start-submit"]');
  refusals.start = await errorOf("start-error");
  await page.goto(`${url}#/run/${encodeURIComponent(runId)}?force=1`);
  await page.locator('[data-testid="prompt-card"]').waitFor({ state: "visible" });
  await page.click('[data-testid="prompt-accept"]');
  refusals.answer = await errorOf("run-error");
  await page.evaluate(() => { document.querySelector('[data-testid="run-error"]').textContent = ""; });
  await page.click('[data-testid="run-pause"]');
  refusals.pause = await errorOf("run-error");
  await page.evaluate(() => { document.querySelector('[data-testid="run-error"]').textContent = ""; });
  await page.fill('[data-testid="abort-reason"]', "viewer tries");
  await page.click('[data-testid="run-abort"]');
  refusals.abort = await errorOf("run-error");
  await page.evaluate(() => { document.querySelector('[data-testid="run-error"]').textContent = ""; });
  await page.click('[data-testid="prompt-cancel"]');
  refusals.cancel = await errorOf("run-error");
  // Resume is off for a run that waits (its state, not the role): switched on by hand, the
  // daemon still refuses the viewer before it looks at the state.
  await page.evaluate(() => {
    document.querySelector('[data-testid="run-error"]').textContent = "";
    document.querySelector('[data-testid="run-resume"]').disabled = false;
  });
  await page.click('[data-testid="run-resume"]');
  refusals.resume = await errorOf("run-error");
  await page.goto(`${url}#/result/${encodeURIComponent(doneId)}?force=1`);
  await page.locator('[data-testid="coef"]').first().waitFor();
  await page.fill('[data-testid="approve-by"]', "A. Viewer");
  await page.click('[data-testid="result-approve"]');
  refusals.approve = await errorOf("result-error");
  await page.evaluate(() => { document.querySelector('[data-testid="result-error"]').textContent = ""; });
  await page.selectOption('[data-testid="resolve-solver"]', "closed-form");
  await page.click('[data-testid="result-resolve"]');
  refusals.resolve = await errorOf("result-error");
  const state = (await (async () => {
    await page.goto(`${url}#/run/${encodeURIComponent(runId)}`);
    await page.waitForFunction(() => document.querySelector('[data-testid="run-state"]')?.textContent?.trim() !== "–");
    return page.textContent('[data-testid="run-state"]');
  })()).trim();
  await browser.close();
  report({
    wrongTokenError,
    storage,
    tokenInUrl: urls.some((u) => u.includes(need("TOKEN"))),
    controls: { ...start, ...run, ...result },
    liveSeqs,
    refusals,
    stateAfter: state,
    problems,
  });
});

// A full standard calibration from the console alone: the start form, both mounting prompts
// accepted by clicking, 54 stops to COMPLETED, the certificate opened and approved. Prints the
// coefficients shown, the events seen and every console problem. Env: CONSOLE_URL, UNIT,
// SOLVER, APPROVER (and SCREENSHOTS to keep the views' pictures).
import { main, need, openWatchedPage, report, shot, shownCoefficients, shownSeqs } from "./lib.mjs";

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, {
    contextOptions: { viewport: { width: 1366, height: 900 } },
    timeoutMs: 120_000,
  });

  await page.goto(`${url}#/bench`);
  await page.locator('[data-testid="bench-instruments"] tr[data-role]').first().waitFor();
  await page.waitForFunction(() => document.querySelector('[data-testid="bench-angle"]')?.textContent?.match(/\d/));
  await shot(page, "bench");

  await page.click('[data-testid="nav-start"]');
  await page.fill('[data-testid="start-unit"]', need("UNIT"));
  // A refusal first: the daemon's message shown at the field it names.
  await page.click('[data-testid="start-submit"]');
  await page.waitForFunction(() => document.querySelector('[data-testid="error-operator"]')?.textContent?.trim());
  const operatorRefusal = (await page.textContent('[data-testid="error-operator"]')).trim();
  await page.fill('[data-testid="start-operator"]', "console test");
  await page.selectOption('[data-testid="start-plan"]', "standard");
  await page.selectOption('[data-testid="start-solver"]', need("SOLVER"));
  await page.fill('[data-testid="start-customer"]', "Test Customer");
  await shot(page, "start");
  await page.click('[data-testid="start-submit"]');
  await page.waitForURL(/#\/run\//);
  const runId = decodeURIComponent(page.url().split("#/run/")[1].split("?")[0]);

  const prompts = [];
  const state = page.locator('[data-testid="run-state"]');
  const card = page.locator('[data-testid="prompt-card"]');
  for (;;) {
    const s = (await state.textContent()).trim();
    if (["COMPLETED", "FAILED", "ABORTED"].includes(s)) break;
    // Turn prompts are the simulated operator's: it turns the head, the engine sees it still at
    // the target and moves on. Mounting prompts are the person's: click.
    const kind = (await card.isVisible()) ? await card.getAttribute("data-kind") : null;
    if (kind === "mount" || kind === "wrong_mounting" || kind === "mount_check") {
      const text = (await page.textContent('[data-testid="prompt-text"]')).trim();
      // The card and its drawing are drawn together; read the prompt the card shows now (it
      // may have moved on since its kind was read) and give its drawing a moment.
      const drawing = page.locator('[data-testid="prompt-card"] [data-testid="mounting-drawing"]');
      await drawing.first().waitFor({ state: "attached", timeout: 5_000 }).catch(() => {});
      const mounting = (await drawing.count()) ? await drawing.first().getAttribute("data-mounting") : null;
      if (!prompts.length) await shot(page, "run-prompt");
      prompts.push({ kind, text, mounting });
      const id = await card.getAttribute("data-prompt-id");
      await page.click('[data-testid="prompt-accept"]');
      // Answered: the card closes, or shows the next prompt.
      await page.waitForFunction((answered) => {
        const c = document.querySelector('[data-testid="prompt-card"]');
        return !c || c.hidden || c.dataset.promptId !== answered;
      }, id);
      continue;
    }
    await page.waitForTimeout(50);
  }
  const finalState = (await state.textContent()).trim();
  if (finalState !== "COMPLETED") {
    const banner = await page.textContent('[data-testid="run-banner"]').catch(() => "");
    throw new Error(`the run ended ${finalState}: ${banner}`);
  }
  await page.waitForFunction(() => document.querySelector('[data-testid="run-stops"]')?.textContent?.includes("/"));
  const stops = (await page.textContent('[data-testid="run-stops"]')).trim();
  await page.locator('[data-testid="run-result-link"]').waitFor({ state: "visible" });
  await shot(page, "run");
  const seqs = await shownSeqs(page);

  await page.click('[data-testid="run-result-link"]');
  await page.locator('[data-testid="coef"]').first().waitFor();
  const coefficients = await shownCoefficients(page);
  await page.click('[data-testid="result-certificate"]');
  const frame = page.frameLocator('[data-testid="certificate-frame"]');
  await frame.locator("body").waitFor();
  const draftText = await frame.locator("body").innerText();
  await page.fill('[data-testid="approve-by"]', need("APPROVER"));
  await page.click('[data-testid="result-approve"]');
  await page.waitForFunction(
    (by) => document.querySelector('[data-testid="result-approved-by"]')?.textContent?.includes(by),
    need("APPROVER"),
  );
  await page.click('[data-testid="result-certificate"]');
  // The frame is sandboxed (an opaque origin): read it through Playwright, not the page.
  let approvedText = "";
  for (let i = 0; i < 200 && !approvedText.includes(need("APPROVER")); i++) {
    await page.waitForTimeout(50);
    approvedText = await frame.locator("body").innerText().catch(() => "");
  }
  await shot(page, "result");

  await page.click('[data-testid="nav-runs"]');
  await page.locator(`[data-testid="runs-table"] tr[data-run-id="${runId}"]`).waitFor();
  await shot(page, "runs");
  await page.goto(`${url}#/history/${encodeURIComponent(need("UNIT"))}`);
  await page.locator('[data-testid="history-plot"]').first().waitFor();
  await shot(page, "history");
  await page.waitForTimeout(300);
  await browser.close();
  report({
    operatorRefusal,
    runId,
    finalState,
    stops,
    prompts,
    seqs,
    coefficients,
    draftMentionsApprover: draftText.includes(need("APPROVER")),
    approvedMentionsApprover: approvedText.includes(need("APPROVER")),
    problems,
  });
});

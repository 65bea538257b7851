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
  const answered = new Set();
  const state = page.locator('[data-testid="run-state"]');
  const card = page.locator('[data-testid="prompt-card"]');
  for (;;) {
    const s = (await state.textContent()).trim();
    if (["COMPLETED", "FAILED", "ABORTED"].includes(s)) break;
    // Turn prompts are the simulated operator's: it turns the head, the engine sees it still at
    // the target and moves on. Mounting prompts are the person's: click.
    // One snapshot of the card (kind, prompt, text, drawing), taken in the page at once, so
    // that a card moving on to the next prompt between two reads cannot mix them.
    const shown = await card.evaluate((c) =>
      c.hidden
        ? null
        : {
            kind: c.dataset.kind,
            id: c.dataset.promptId,
            text: c.querySelector('[data-testid="prompt-text"]')?.textContent?.trim() ?? "",
            mounting: c.querySelector('[data-testid="mounting-drawing"]')?.getAttribute("data-mounting") ?? null,
          },
    );
    const kind = shown?.kind ?? null;
    if ((kind === "mount" || kind === "wrong_mounting" || kind === "mount_check") && !answered.has(shown.id)) {
      if (!prompts.length) await shot(page, "run-prompt");
      const id = shown.id;
      // Clicked in the page only if the card still shows this prompt (a click on a card that
      // closed meanwhile would wait for it for ever).
      const clicked = await page.evaluate((want) => {
        const c = document.querySelector('[data-testid="prompt-card"]');
        const accept = document.querySelector('[data-testid="prompt-accept"]');
        if (!c || c.hidden || c.dataset.promptId !== want || !accept || accept.disabled) return false;
        accept.click();
        return true;
      }, id);
      if (!clicked) continue;
      answered.add(id);
      prompts.push({ kind, text: shown.text, mounting: shown.mounting });
      // Answered: the card closes, or shows the next prompt.
      await page.waitForFunction((done) => {
        const c = document.querySelector('[data-testid="prompt-card"]');
        return !c || c.hidden || c.dataset.promptId !== done;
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

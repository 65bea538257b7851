// The pass check's question answered from the attention bar: the page sits on Bench while a
// run goes on (mountings accepted in the bar); when the pass check names a stop, the bar reads
// "Measure again" / "Keep it" with a reason field, Keep without a reason is refused on the page
// (the prompt stays open), and Keep with the reason typed closes it.
// Env: CONSOLE_URL, READY_FILE (written once the page is on Bench), REASON.
import { writeFileSync } from "node:fs";
import { main, need, openWatchedPage, report } from "./lib.mjs";

/** The bar as shown now. */
const snapshot = (page) =>
  page.evaluate(() => {
    const bar = document.querySelector('[data-testid="attention"]');
    const text = (id) => document.querySelector(`[data-testid="${id}"]`)?.textContent?.trim() ?? "";
    const reason = document.querySelector('[data-testid="attention-reason"]');
    return {
      hidden: !bar || bar.hidden,
      kind: bar?.dataset.kind ?? "",
      id: bar?.dataset.promptId ?? "",
      text: text("attention-text"),
      accept: text("attention-accept"),
      cancel: text("attention-cancel"),
      reasonShown: !!reason && !reason.hidden,
      title: document.title,
    };
  });

/** Accepts the mounting prompt `s` shows in the bar, once per prompt (`accepted` keeps them). */
const acceptMounting = async (page, s, accepted) => {
  if (s.hidden || !s.kind.startsWith("mount") || accepted.has(s.id)) return;
  const clicked = await page.evaluate(() => {
    const b = document.querySelector('[data-testid="attention-accept"]');
    if (!b || b.disabled) return false;
    b.click();
    return true;
  });
  if (clicked) accepted.add(s.id);
};

main(async () => {
  const url = need("CONSOLE_URL");
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { timeoutMs: 150_000 });
  await page.goto(`${url}#/bench`);
  await page.locator('[data-testid="bench-instruments"] tr[data-role]').first().waitFor();
  writeFileSync(need("READY_FILE"), "ready\n");

  const deadline = Date.now() + 150_000;
  const accepted = new Set();
  let asked = null;
  for (;;) {
    if (Date.now() > deadline) throw new Error("no remeasure prompt within 150 s");
    const s = await snapshot(page);
    if (!s.hidden && s.kind === "remeasure") {
      asked = s;
      break;
    }
    await acceptMounting(page, s, accepted);
    await page.waitForTimeout(25);
  }
  // Keep without a reason: refused on the page, the prompt still open.
  await page.locator('[data-testid="attention-cancel"]').click();
  await page.waitForTimeout(300);
  const refused = await snapshot(page);
  await page.locator('[data-testid="attention-reason"]').fill(need("REASON"));
  await page.locator('[data-testid="attention-cancel"]').click();
  let after = null;
  for (;;) {
    if (Date.now() > deadline) throw new Error("the remeasure prompt stayed open");
    const s = await snapshot(page);
    if (s.id !== asked.id) {
      after = s;
      break;
    }
    await page.waitForTimeout(25);
  }
  // The rest of the run: the second mounting accepted in the bar, until the bar is gone.
  for (;;) {
    if (Date.now() > deadline) throw new Error("the run did not end within 150 s");
    const s = await snapshot(page);
    await acceptMounting(page, s, accepted);
    if (accepted.size >= 2 && s.hidden && s.title === "trical") break;
    await page.waitForTimeout(25);
  }
  await browser.close();
  report({ asked, refused, after, mountings: accepted.size, problems });
});

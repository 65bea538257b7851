// Shared by the console's browser scripts: Debian's Chromium driven by Playwright, every console
// message and page error collected, the result printed as one JSON line for the Rust test.
import { chromium } from "playwright";

/** Debian's Chromium (Playwright cannot download its own here). */
export const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

/** Launches headless Chromium. */
export async function launch() {
  return chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox"] });
}

/** A page whose console warnings/errors and uncaught errors land in `problems`, each marked
 * `[t=<ms since the epoch>]` (so a test can tell when it happened). */
export async function watchedPage(context, problems, label = "page") {
  const page = await context.newPage();
  globalThis.lastPage = page;
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warning") {
      problems.push(`[t=${Date.now()}] ${label} console ${m.type()}: ${m.text()}`);
    }
  });
  page.on("pageerror", (e) => problems.push(`[t=${Date.now()}] ${label} page error: ${e.message}`));
  return page;
}

/** Headless Chromium and one watched page in a new context of `contextOptions` (a viewport, TLS
 * errors ignored, ...), its actions timing out after `timeoutMs`. */
export async function openWatchedPage(problems, { contextOptions = {}, timeoutMs = 60_000 } = {}) {
  const browser = await launch();
  const page = await watchedPage(await browser.newContext(contextOptions), problems);
  page.setDefaultTimeout(timeoutMs);
  return { browser, page };
}

/** The environment variable `name`, or a failure saying it is needed. */
export function need(name) {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set`);
  return v;
}

/** Prints the script's result for the Rust test (the last line of stdout). */
export function report(value) {
  process.stdout.write(`RESULT ${JSON.stringify(value)}\n`);
}

/** A screenshot into $SCREENSHOTS (the README's pictures), when set. */
export async function shot(page, name) {
  const dir = process.env.SCREENSHOTS;
  if (dir) await page.screenshot({ path: `${dir}/${name}.png` });
}

/** The run view's ordered event sequence numbers. */
export async function shownSeqs(page) {
  return page.$$eval('[data-testid="event-log"] > li', (items) => items.map((li) => Number(li.dataset.seq)));
}

/** Every coefficient the result view shows, by name, as the full double. */
export async function shownCoefficients(page) {
  return page.$$eval('[data-testid="coef"]', (cells) =>
    Object.fromEntries(cells.map((c) => [c.dataset.name, Number(c.dataset.value)])),
  );
}

/** The longest a script may run (SCRIPT_DEADLINE_S, default 240 s): a page stuck in a loop
 * or a wait fails the script with a screenshot instead of hanging the suite. */
const DEADLINE_MS = 1000 * Number(process.env.SCRIPT_DEADLINE_S || 240);

/** Runs `body`, and on failure (or past the deadline) reports the error with a screenshot path
 * for the test. */
export async function main(body) {
  let timer;
  const deadline = new Promise((_, reject) => {
    timer = setTimeout(() => reject(new Error(`the script did not finish within ${DEADLINE_MS / 1000} s`)), DEADLINE_MS);
  });
  try {
    await Promise.race([body(), deadline]);
    clearTimeout(timer);
  } catch (e) {
    process.stderr.write(`${e.stack || e}\n`);
    const page = globalThis.lastPage;
    if (page && !page.isClosed()) {
      const path = `${process.env.FAILURE_DIR || "/tmp"}/console-failure.png`;
      await page.screenshot({ path, fullPage: true }).catch(() => {});
      const text = await page.locator("body").innerText().catch(() => "");
      process.stderr.write(`page at failure (${page.url()}), screenshot ${path}:\n${text.slice(0, 3000)}\n`);
    }
    process.exit(1);
  }
}

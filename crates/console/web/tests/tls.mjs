// The console over TLS: the page loads from https://, asks for the token, and its calls work
// (the protocol the browser used is reported: HTTP/2 over TLS). The daemon's certificate is
// self-signed for the test, so certificate errors are ignored; nothing else is. Env:
// CONSOLE_URL (https://...), TOKEN.
import { main, need, openWatchedPage, report } from "./lib.mjs";

main(async () => {
  const problems = [];
  const { browser, page } = await openWatchedPage(problems, { contextOptions: { ignoreHTTPSErrors: true } });
  await page.goto(`${need("CONSOLE_URL")}#/bench`);
  await page.locator('[data-testid="token-input"]').waitFor();
  await page.fill('[data-testid="token-input"]', need("TOKEN"));
  await page.click('[data-testid="token-submit"]');
  await page.waitForFunction(() => document.querySelector('[data-testid="role"]')?.textContent?.trim());
  await page.locator('[data-testid="bench-instruments"] tr[data-role]').first().waitFor();
  const role = (await page.textContent('[data-testid="role"]')).trim();
  const protocols = await page.evaluate(() =>
    [...new Set(performance.getEntriesByType("resource").concat(performance.getEntriesByType("navigation")).map((e) => e.nextHopProtocol))],
  );
  const instruments = await page.locator('[data-testid="bench-instruments"] tr[data-role]').count();
  await browser.close();
  report({ role, protocols, instruments, problems });
});

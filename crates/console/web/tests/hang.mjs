// A script that never finishes, for the tests of the deadlines themselves
// (crates/testkit/tests/browser_deadlines.rs). HANG=inside: inside main(), whose deadline
// (SCRIPT_DEADLINE_S) must end it; HANG=outside: before main(), where only run_script's
// kill-after limit can.
import { main } from "./lib.mjs";

if (process.env.HANG === "outside") {
  setInterval(() => {}, 1000);
} else {
  main(async () => {
    await new Promise(() => {});
  });
}

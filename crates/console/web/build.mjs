// Builds the console: the trical.v1 client generated from ../../../proto (buf + protoc-gen-es),
// then src/main.ts bundled and minified by esbuild, with static/ copied beside it.
//
//   node build.mjs              writes ../dist (committed: the daemon embeds it)
//   node build.mjs --out DIR    writes DIR instead (the drift test compares DIR with ../dist)
//
// Nothing here fetches from the network: run `npm ci` first (scripts/install-test-deps.sh does).
import { execFileSync } from "node:child_process";
import { copyFileSync, mkdirSync, readdirSync, rmSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import * as esbuild from "esbuild";

const here = dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);
const outIndex = args.indexOf("--out");
const out = resolve(outIndex >= 0 ? args[outIndex + 1] : join(here, "..", "dist"));

execFileSync(join(here, "node_modules", ".bin", "buf"), ["generate"], {
  cwd: here,
  stdio: "inherit",
});

rmSync(out, { recursive: true, force: true });
mkdirSync(out, { recursive: true });
await esbuild.build({
  entryPoints: [join(here, "src", "main.ts")],
  bundle: true,
  minify: true,
  format: "esm",
  target: ["es2020"],
  legalComments: "none",
  charset: "utf8",
  outfile: join(out, "console.js"),
  logLevel: "warning",
});
for (const name of readdirSync(join(here, "static"))) {
  copyFileSync(join(here, "static", name), join(out, name));
}
console.log(`console built into ${out}`);

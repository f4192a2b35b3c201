// ctest's OpenAPI check: starts `unveil serve`, fetches /api/v1/openapi.json and validates it with an OpenAPI
// validator (the schema of the version the document declares, and every $ref resolved), so that client generators
// can use it. Exits 77 (skipped) without node_modules.
import { existsSync } from "node:fs";
import { join } from "node:path";
import { testsDir } from "./support/environment.mjs";

const SKIPPED = 77;
if (!existsSync(join(testsDir, "node_modules", "@apidevtools", "swagger-parser"))) {
  console.log("skipped: run npm ci in tests/web first");
  process.exit(SKIPPED);
}
const { default: SwaggerParser } = await import("@apidevtools/swagger-parser");
const { startServer } = await import("./support/unveil_server.mjs");

const server = await startServer({ demoSize: 16 });
let failed = false;
try {
  const response = await fetch(new URL("/api/v1/openapi.json", server.url));
  if (!response.ok) throw new Error(`GET /api/v1/openapi.json answered ${response.status}`);
  const document = await response.json();
  const api = await SwaggerParser.validate(structuredClone(document));
  const operations = Object.values(api.paths).reduce((n, item) => n + Object.keys(item).length, 0);
  console.log(`valid OpenAPI ${api.openapi} document: ${Object.keys(api.paths).length} paths, ${operations} operations`);
} catch (error) {
  failed = true;
  console.error(`invalid OpenAPI document: ${error.message}`);
  for (const detail of error.details ?? []) console.error(JSON.stringify(detail));
} finally {
  await server.stop();
}
process.exit(failed ? 1 : 0);

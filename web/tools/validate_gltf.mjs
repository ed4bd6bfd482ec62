// Validates glTF files with the Khronos glTF validator (npm gltf-validator).
//   node web/tools/validate_gltf.mjs FILE.glb…
// Prints one JSON line per file: {"file", "errors", "warnings", "infos", "messages": [first errors and warnings]};
// exits 1 when any file has an error.
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

let failed = false;
for (const file of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(await readFile(file)), {
    uri: file,
    maxIssues: 100,
    externalResourceFunction: () => Promise.reject(new Error("a .glb we write refers to no external resource")),
  });
  const issues = report.issues;
  const messages = issues.messages.filter((m) => m.severity <= 1).slice(0, 10)
    .map((m) => `${m.severity === 0 ? "error" : "warning"} ${m.code} at ${m.pointer}: ${m.message}`);
  console.log(JSON.stringify({ file, errors: issues.numErrors, warnings: issues.numWarnings, infos: issues.numInfos, messages }));
  failed ||= issues.numErrors > 0;
}
process.exit(failed ? 1 : 0);

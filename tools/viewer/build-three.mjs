// Bundles the parts of three.js the viewer uses (three-entry.js) into one minified script that
// defines the global THREE, and copies three.js's licence beside it, in
// coordinator/assets/vendor/three/. `--check` builds to memory and fails if the vendored copy
// differs (CI runs it, so the committed bundle is the one the pinned versions make).
import { build } from 'esbuild';
import { readFileSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const out = join(here, '..', '..', 'coordinator', 'assets', 'vendor', 'three');
const version = JSON.parse(readFileSync(join(here, 'node_modules', 'three', 'package.json'), 'utf8')).version;
const result = await build({
  entryPoints: [join(here, 'three-entry.js')],
  bundle: true,
  format: 'iife',
  globalName: 'THREE',
  minify: true,
  legalComments: 'none',
  target: 'es2020',
  write: false,
  banner: { js: `/* three.js ${version} (MIT licence: LICENSE beside this file), bundled by tools/viewer/build-three.mjs */` },
});
const files = {
  'three.iife.min.js': result.outputFiles[0].text,
  LICENSE: readFileSync(join(here, 'node_modules', 'three', 'LICENSE'), 'utf8'),
};
if (process.argv.includes('--check')) {
  let stale = [];
  for (const [name, text] of Object.entries(files)) {
    let have = '';
    try { have = readFileSync(join(out, name), 'utf8'); } catch { /* missing: stale */ }
    if (have !== text) stale.push(name);
  }
  if (stale.length) {
    console.error(`vendored three.js differs from what tools/viewer makes: ${stale.join(', ')}; run npm run build-three there`);
    process.exit(1);
  }
  console.log(`vendored three.js ${version} is what the pinned versions make`);
} else {
  for (const [name, text] of Object.entries(files)) writeFileSync(join(out, name), text);
  console.log(`wrote three.js ${version} to ${out} (${files['three.iife.min.js'].length} bytes)`);
}

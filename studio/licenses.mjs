// Write LICENSES.txt beside the built page: the licence of every npm package the bundle
// includes (the production dependencies in package-lock.json), sorted by name, so that the
// output is the same on every machine.
import { readFileSync, readdirSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';

const here = import.meta.dirname;
const outDir = process.env.STUDIO_OUT || resolve(here, '../nnpid_cosim/studio/static');
const lock = JSON.parse(readFileSync(join(here, 'package-lock.json'), 'utf8'));
const parts = [
  'Third-party software in the nnpid-cosim studio page (nnpid_cosim/studio/static/assets),',
  'built from the npm packages below (studio/package-lock.json). Their licences follow.',
  '',
];
const entries = Object.entries(lock.packages)
  .filter(([key, meta]) => key.startsWith('node_modules/') && !meta.dev)
  .sort(([a], [b]) => (a < b ? -1 : a > b ? 1 : 0));
for (const [key, meta] of entries) {
  const dir = join(here, key);
  const name = key.slice('node_modules/'.length);
  const files = readdirSync(dir).filter((f) => /^(licen[cs]e|copying|notice)/i.test(f)).sort();
  parts.push('='.repeat(78), `${name} ${meta.version} (${meta.license || 'see below'})`, '='.repeat(78));
  if (!files.length) parts.push(`(no licence file in the package; its package.json says: ${meta.license})`);
  for (const f of files) parts.push(readFileSync(join(dir, f), 'utf8').trim(), '');
  parts.push('');
}
writeFileSync(join(outDir, 'LICENSES.txt'), parts.join('\n'));

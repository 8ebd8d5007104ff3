// The diagram document (the server's nnpid_cosim.studio.document): helpers over its tree.
export function clone(value) {
  return JSON.parse(JSON.stringify(value));
}

const ARROW = /^\s*(\S+)\s*->\s*(\S+)\s*$/;

// "a.y -> b.u" -> {source: 'a', sourcePort: 'y', target: 'b', targetPort: 'u'}, or null
export function parseWire(text) {
  const m = ARROW.exec(text);
  if (!m) return null;
  const [sb, ...sp] = m[1].split('.');
  const [tb, ...tp] = m[2].split('.');
  return { source: sb, sourcePort: sp.join('.'), target: tb, targetPort: tp.join('.') };
}

// The blocks and connections at a subsystem path (['sub', 'inner']): the object itself.
export function levelOf(doc, path) {
  let level = doc;
  for (const name of path) level = level.blocks[name];
  if (!level.blocks) level.blocks = {};
  if (!level.connections) level.connections = [];
  return level;
}

export function prefixOf(path) {
  return path.length ? `${path.join('.')}.` : '';
}

// Every block name of the document, inner ones dotted, in document order.
export function allNames(blocks, prefix = '') {
  const names = [];
  for (const [name, spec] of Object.entries(blocks || {})) {
    names.push(prefix + name);
    if (spec.blocks) names.push(...allNames(spec.blocks, `${prefix}${name}.`));
  }
  return names;
}

export function freshName(blocks, type) {
  const base = type.replace(/[^A-Za-z0-9_]/g, '').toLowerCase() || 'block';
  let i = 1;
  while (`${base}${i}` in blocks) i += 1;
  return `${base}${i}`;
}

// Remove a block (and every wire and layout entry of it and of its inner blocks).
export function removeBlock(doc, path, name) {
  const level = levelOf(doc, path);
  delete level.blocks[name];
  level.connections = level.connections.filter((c) => {
    const w = parseWire(c);
    return !w || (w.source !== name && w.target !== name);
  });
  const full = prefixOf(path) + name;
  for (const key of Object.keys(doc.layout || {})) {
    if (key === full || key.startsWith(`${full}.`)) delete doc.layout[key];
  }
}

// A POSIX relative path from folder `from` to file `to` (both relative to the workspace).
export function relativePath(from, to) {
  const a = from ? from.split('/').filter(Boolean) : [];
  const b = to.split('/').filter(Boolean);
  let i = 0;
  while (i < a.length && i < b.length - 1 && a[i] === b[i]) i += 1;
  return [...a.slice(i).map(() => '..'), ...b.slice(i)].join('/');
}

export function folderOf(path) {
  if (!path) return '';
  const i = path.lastIndexOf('/');
  return i < 0 ? '' : path.slice(0, i);
}

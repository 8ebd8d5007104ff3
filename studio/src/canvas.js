// The canvas of one level of the document: Svelte Flow nodes (blocks) and edges (wires),
// with each block's ports, problems and run failure, and each wire's width and unit.
import { NODE_WIDTH } from './layout.js';
import { clone, levelOf, parseWire, prefixOf } from './doc.js';

function wireLabel(ports, block, port) {
  const p = ports[block]?.outputs?.find((q) => q.name === port);
  return p ? `[${p.width}] ${p.unit || '1'}` : '';
}

export function canvasOf({ doc, level, ports, problems, palette, selected, runFailure, onopen }) {
  const lvl = levelOf(clone(doc), level);
  const prefix = prefixOf(level);
  let x = 40;
  const nodes = Object.entries(lvl.blocks).map(([name, spec]) => {
    const full = prefix + name;
    const at = doc.layout?.[full] || [(x += NODE_WIDTH + 60), 60];
    return {
      id: name, type: 'block', position: { x: at[0], y: at[1] }, selected: selected === full,
      data: {
        name, full, type: spec.type, ports: ports[full],
        summary: palette?.types?.[spec.type]?.help?.summary,
        controller: spec.params?.name ? spec.params.name.replaceAll('"', '') : '',
        problems: problems.filter((p) => p.block === full).map((p) => p.message),
        failed: runFailure?.block === full ? runFailure.message : '',
        onopen,
      },
    };
  });
  const bad = new Set(problems.map((p) => p.wire).filter(Boolean));
  const edges = [];
  for (const text of lvl.connections) {
    const w = parseWire(text);
    if (!w) continue;
    edges.push({
      id: text, type: 'smoothstep', source: w.source, sourceHandle: w.sourcePort,
      target: w.target, targetHandle: w.targetPort, class: bad.has(text) ? 'bad' : '',
      label: wireLabel(ports, prefix + w.source, w.sourcePort),
    });
  }
  return { nodes, edges };
}

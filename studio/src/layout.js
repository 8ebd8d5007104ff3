// Automatic layout with ELK's layered algorithm: signals flow left to right, inputs on the
// west side of a block and outputs on the east, in port order.
import ELK from 'elkjs/lib/elk.bundled.js';

const elk = new ELK();

export const NODE_WIDTH = 170;
export function nodeHeight(ports) {
  const n = Math.max(ports?.inputs?.length || 0, ports?.outputs?.length || 0, 1);
  return 38 + 20 * n;
}

// blocks: [{id, ports: {inputs: [{name}], outputs: [...]}}]; wires: [{source, sourcePort, target, targetPort}]
export async function layoutBlocks(blocks, wires) {
  // a large diagram trades straight wires (Brandes-Koepf placement) for a faster placement
  const large = blocks.length > 30
    ? { 'elk.layered.nodePlacement.strategy': 'SIMPLE', 'elk.layered.compaction.postCompaction.strategy': 'NONE' }
    : {};
  const graph = {
    id: 'root',
    layoutOptions: {
      'elk.algorithm': 'layered',
      'elk.direction': 'RIGHT',
      'elk.spacing.nodeNode': '40',
      'elk.layered.spacing.nodeNodeBetweenLayers': '70',
      'elk.portConstraints': 'FIXED_ORDER',
      'elk.edgeRouting': 'POLYLINE', // the canvas draws its own wires: the cheapest routing
      'elk.layered.thoroughness': '1', // one pass of crossing minimisation: block diagrams are sparse
      ...large,
    },
    children: blocks.map((b) => ({
      id: b.id,
      width: NODE_WIDTH,
      height: nodeHeight(b.ports),
      layoutOptions: { 'elk.portConstraints': 'FIXED_ORDER' },
      ports: [
        ...(b.ports?.inputs || []).map((p, i) => ({ id: `${b.id}::in::${p.name}`, layoutOptions: { 'elk.port.side': 'WEST', 'elk.port.index': String(i) } })),
        ...(b.ports?.outputs || []).map((p, i) => ({ id: `${b.id}::out::${p.name}`, layoutOptions: { 'elk.port.side': 'EAST', 'elk.port.index': String(i) } })),
      ],
    })),
    edges: [],
  };
  const ids = new Set(graph.children.flatMap((c) => c.ports.map((p) => p.id)));
  wires.forEach((w, i) => {
    const s = `${w.source}::out::${w.sourcePort}`;
    const t = `${w.target}::in::${w.targetPort}`;
    if (ids.has(s) && ids.has(t)) graph.edges.push({ id: `e${i}`, sources: [s], targets: [t] });
  });
  const laid = await elk.layout(graph);
  const positions = {};
  for (const c of laid.children) positions[c.id] = [Math.round(c.x * 10) / 10, Math.round(c.y * 10) / 10];
  return positions;
}

// ELK is compiled Java (GWT): its first layout pays for the engine's warm-up. The page lays
// out a three-block chain while it loads, so that opening a diagram does not.
export function warmUp() {
  const ports = { inputs: [{ name: 'u' }], outputs: [{ name: 'y' }] };
  return layoutBlocks(['a', 'b', 'c'].map((id) => ({ id, ports })), [
    { source: 'a', sourcePort: 'y', target: 'b', targetPort: 'u' },
    { source: 'b', sourcePort: 'y', target: 'c', targetPort: 'u' },
  ]);
}

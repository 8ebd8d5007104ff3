<script>
  // The studio: palette, canvas, parameter form, run controls and scopes over one diagram
  // document; every edit is checked by the server (the diagram-file loader and the
  // diagram's checks), and a refused wire or parameter is not applied.
  import { SvelteFlow, Background, Controls, MiniMap } from '@xyflow/svelte';
  import '@xyflow/svelte/dist/style.css';
  import BlockNode from './BlockNode.svelte';
  import Palette from './Palette.svelte';
  import Params from './Params.svelte';
  import Scope from './Scope.svelte';
  import Results from './Results.svelte';
  import FlowHooks from './FlowHooks.svelte';
  import { canvasOf } from './canvas.js';
  import { get, post, run as startRun } from './api.js';
  import { createHistory } from './history.js';
  import { layoutBlocks, NODE_WIDTH, nodeHeight, warmUp } from './layout.js';
  import { clone, parseWire, levelOf, prefixOf, allNames, freshName, removeBlock, relativePath, folderOf } from './doc.js';

  const nodeTypes = { block: BlockNode };
  const history = createHistory();

  let session = $state(null);
  let palette = $state.raw(null);
  let files = $state.raw([]);
  let path = $state('');
  let doc = $state.raw(null);
  let ports = $state.raw({});
  let problems = $state.raw([]);
  let refusal = $state('');
  let status = $state('idle');
  let mode = $state('normal');
  let level = $state.raw([]);
  let selected = $state(null);
  let nodes = $state.raw([]);
  let edges = $state.raw([]);
  let result = $state.raw(null);
  let runFailure = $state.raw(null);
  let controllerInfo = $state.raw({});
  let page = $state(location.hash.startsWith('#results=') ? decodeURIComponent(location.hash.slice(9)) : '');
  let message = $state('');
  let running = $state(null);
  let canvas = $state(null);
  let viewport = $state({ x: 0, y: 0, zoom: 1 });
  let flow = null; // fitView, toFlow (FlowHooks)
  const fit = () => setTimeout(() => flow?.fitView({ padding: 0.15, maxZoom: 1 }), 30);

  // test hooks and timings, read by tests and benchmarks
  const hooks = { result: null, document: null, layoutMs: null, openMs: null, scopeMs: null, doneAt: null, scopeAt: null };
  window.studio = hooks;

  const baseFolder = () => folderOf(path);

  async function start() {
    [session, palette] = await Promise.all([get('/api/session'), get('/api/palette'), warmUp()]);
    await refreshFiles();
    if (session.file) await open(session.file);
    else newDocument();
  }
  async function refreshFiles() { files = (await get('/api/files')).files; }

  function newDocument() {
    doc = { description: '', run: { step: '0.001', t_end: '1.0' }, blocks: {}, connections: [], layout: {} };
    ports = {}; problems = []; level = []; history.clear(); rebuild();
  }

  async function open(file) {
    const t0 = performance.now();
    try {
      const opened = await get('/api/open', { path: file });
      path = opened.path;
      doc = opened.document;
      ports = opened.ports;
      problems = opened.problems;
      level = []; selected = null; result = null; runFailure = null; refusal = '';
      history.clear();
      await ensureLayout();
      rebuild();
      fit();
      hooks.openMs = performance.now() - t0;
      message = opened.loaded ? `opened ${path}` : `opened ${path}: the loader refused it`;
      status = 'idle';
    } catch (e) {
      refusal = e.message;
    }
  }

  // give every block of the shown level a position (ELK) when one lacks it
  async function ensureLayout(force = false) {
    const lvl = levelOf(clone(doc), level);
    const names = Object.keys(lvl.blocks);
    const prefix = prefixOf(level);
    if (!force && names.every((n) => doc.layout?.[prefix + n])) return;
    const t0 = performance.now();
    const positions = await layoutBlocks(
      names.map((n) => ({ id: n, ports: ports[prefix + n] })),
      lvl.connections.map(parseWire).filter(Boolean),
    );
    const next = clone(doc);
    next.layout = next.layout || {};
    for (const n of names) next.layout[prefix + n] = positions[n];
    next.layout = ordered(next, next.layout);
    doc = next;
    hooks.layoutMs = performance.now() - t0;
  }
  // the layout in document order (as the server writes it)
  function ordered(d, layout) {
    const out = {};
    for (const n of allNames(d.blocks)) if (layout[n]) out[n] = layout[n];
    return out;
  }

  function problemsOf(full) {
    return problems.filter((p) => p.block === full).map((p) => p.message);
  }

  function rebuild() {
    if (!doc) return;
    hooks.document = doc;
    ({ nodes, edges } = canvasOf({ doc, level, ports, problems, palette, selected, runFailure, onopen: openSubsystem }));
  }
  function openSubsystem(name) {
    level = [...level, name];
    selected = null;
    ensureLayout().then(() => { rebuild(); fit(); });
  }

  async function check(next) {
    return post('/api/check', { document: next, path: path || null });
  }

  // apply an edit: check it on the server; `refuse(checked)` gives a message to refuse it
  async function edit(mutate, refuse = () => '') {
    const next = clone(doc);
    mutate(next);
    const checked = await check(next);
    const why = refuse(checked, next);
    if (why) { refusal = why; return false; }
    history.push(doc);
    doc = next;
    problems = checked.problems;
    ports = { ...ports, ...checked.ports };
    refusal = '';
    rebuild();
    return true;
  }

  function connect(connection) {
    const prefix = prefixOf(level);
    const wire = `${connection.source}.${connection.sourceHandle} -> ${connection.target}.${connection.targetHandle}`;
    const before = new Set(problems.map((p) => p.message));
    edit((d) => levelOf(d, level).connections.push(wire), (checked) => {
      const dotted = `${prefix}${connection.source}.${connection.sourceHandle} -> ${prefix}${connection.target}.${connection.targetHandle}`;
      const mine = checked.problems.find((p) => p.wire === wire || p.wire === dotted);
      if (mine) return mine.message;
      if (!checked.loaded) return checked.problems[0]?.message;
      // a wire that makes any new problem (an algebraic loop, a width) is refused too
      const fresh = checked.problems.find((p) => !before.has(p.message) && !p.message.includes('is not connected'));
      return fresh ? fresh.message : '';
    });
    return null; // the wire is drawn when the server has accepted it
  }

  async function addBlock(type, at = null) {
    const lvl = levelOf(clone(doc), level);
    const name = freshName(lvl.blocks, type);
    const params = type === 'Controller' ? { name: '"pid"' } : {};
    const spec = { type, params };
    if (type === 'Subsystem') Object.assign(spec, { blocks: {}, connections: [] });
    const position = at || centre();
    await edit((d) => {
      levelOf(d, level).blocks[name] = spec;
      d.layout = ordered(d, { ...(d.layout || {}), [prefixOf(level) + name]: position.map((v) => Math.round(v * 10) / 10) });
    });
    selected = prefixOf(level) + name;
    rebuild();
  }
  // the middle of the visible canvas, in canvas coordinates (a little offset per new block)
  function centre() {
    const rect = canvas.getBoundingClientRect();
    const p = flow ? flow.toFlow({ x: rect.left + rect.width / 2, y: rect.top + rect.height / 3 })
      : { x: 40, y: 40 };
    let [x, y] = [Math.round(p.x - NODE_WIDTH / 2), Math.round(p.y)];
    const boxes = Object.entries(doc.layout || {}).map(([n, xy]) => [xy[0], xy[1], nodeHeight(ports[n])]);
    const hits = () => boxes.some(([bx, by, bh]) => x < bx + NODE_WIDTH + 30 && bx < x + NODE_WIDTH + 30 && y < by + bh + 30 && by < y + 90);
    for (let i = 0; i < 200 && hits(); i += 1) y += 30;
    return [x, y];
  }
  function addFmu(file) {
    addBlock('FMUBlock').then(() => setParam('path', JSON.stringify(relativePath(baseFolder(), file))));
  }

  function drop(event) {
    event.preventDefault();
    const type = event.dataTransfer.getData('application/x-nnpid-block');
    if (!type) return;
    const p = flow.toFlow({ x: event.clientX, y: event.clientY });
    addBlock(type, [p.x, p.y]);
  }

  function selectedSpec() {
    if (!selected || !doc) return null;
    const parts = selected.split('.');
    const lvl = levelOf(clone(doc), parts.slice(0, -1));
    return lvl.blocks[parts.at(-1)] || null;
  }

  async function setParam(key, text) {
    const parts = selected.split('.');
    const before = new Set(problems.map((p) => p.message));
    const full = selected;
    await edit((d) => {
      const spec = levelOf(d, parts.slice(0, -1)).blocks[parts.at(-1)];
      spec.params = spec.params || {};
      if (text === null) delete spec.params[key]; else spec.params[key] = text;
    }, (checked) => {
      if (!checked.loaded) return checked.problems[0]?.message;
      const fresh = checked.problems.find((p) => p.block === full && !before.has(p.message) && !p.message.includes('is not connected'));
      return fresh ? fresh.message : '';
    });
    if (key === 'name' && selectedSpec()?.type === 'Controller') loadControllerInfo();
  }

  async function renameBlock(newName) {
    const parts = selected.split('.');
    const old = parts.at(-1);
    const where = parts.slice(0, -1);
    if (!newName || newName === old) return;
    if (newName in levelOf(clone(doc), where).blocks) { refusal = `a block named ${newName} exists`; return; }
    const prefix = prefixOf(where);
    const ok = await edit((d) => {
      const lvl = levelOf(d, where);
      lvl.blocks = Object.fromEntries(Object.entries(lvl.blocks).map(([k, v]) => [k === old ? newName : k, v]));
      lvl.connections = lvl.connections.map((c) => {
        const w = parseWire(c);
        if (!w) return c;
        const s = w.source === old ? newName : w.source;
        const t = w.target === old ? newName : w.target;
        return `${s}.${w.sourcePort} -> ${t}.${w.targetPort}`;
      });
      const layout = {};
      for (const [k, v] of Object.entries(d.layout || {})) {
        const hit = k === prefix + old || k.startsWith(`${prefix + old}.`);
        layout[hit ? prefix + newName + k.slice((prefix + old).length) : k] = v;
      }
      d.layout = ordered(d, layout);
    }, (checked) => checked.problems.find((p) => p.message.startsWith('block name'))?.message || '');
    if (ok) { selected = prefix + newName; rebuild(); }
  }

  async function deleteSelected() {
    if (!selected) return;
    const parts = selected.split('.');
    await edit((d) => removeBlock(d, parts.slice(0, -1), parts.at(-1)));
    selected = null;
    rebuild();
  }

  async function beforeDelete({ nodes: gone, edges: cut }) {
    const lvlPath = level;
    await edit((d) => {
      for (const n of gone) removeBlock(d, lvlPath, n.id);
      const lvl = levelOf(d, lvlPath);
      const ids = new Set(cut.map((e) => e.id));
      lvl.connections = lvl.connections.filter((c) => !ids.has(c));
    });
    selected = null;
    rebuild();
    return false;
  }

  function dragStop({ nodes: moved }) {
    const prefix = prefixOf(level);
    history.push(doc);
    const next = clone(doc);
    for (const n of moved) next.layout[prefix + n.id] = [Math.round(n.position.x * 10) / 10, Math.round(n.position.y * 10) / 10];
    next.layout = ordered(next, next.layout);
    doc = next;
    hooks.document = doc;
  }

  async function undo() { const d = history.undo(doc); if (d) await restore(d); }
  async function redo() { const d = history.redo(doc); if (d) await restore(d); }
  async function restore(d) {
    doc = d;
    const checked = await check(d);
    problems = checked.problems; ports = { ...ports, ...checked.ports };
    rebuild();
  }

  async function autoLayout() { history.push(doc); await ensureLayout(true); rebuild(); fit(); }

  async function save() {
    const target = path || 'diagram.toml';
    try {
      const saved = await post('/api/save', { document: doc, path: target });
      path = saved.path;
      message = `saved ${saved.path} (${saved.bytes} bytes)`;
      refusal = '';
      refreshFiles();
    } catch (e) { refusal = e.message; }
  }
  async function saveAs() {
    const target = prompt('save as (relative to the workspace)', path || 'diagram.toml');
    if (target) { path = target; await save(); }
  }
  async function exportAs(format) {
    const target = (path || 'diagram.toml').replace(/\.toml$/, `.${format}`);
    try {
      const done = await post('/api/export', { document: doc, path: target, format, base: path || null });
      message = `exported ${done.path} (${done.bytes} bytes)`;
      refusal = '';
      refreshFiles();
    } catch (e) { refusal = e.message; }
  }

  async function run() {
    if (running) { running.stop(); return; }
    status = 'running'; runFailure = null; result = null; hooks.result = null; hooks.doneAt = null; hooks.scopeAt = null; rebuild();
    const live = { time: [], signals: {} };
    let lastDraw = 0;
    running = startRun({ document: doc, path: path || null, mode }, (m) => {
      message = m.rows ? `${m.phase}: ${m.rows} / ${m.total} samples (t = ${m.t.toFixed(3)} s)` : m.phase;
      if (!m.chunk) return;
      live.time.push(...m.chunk.time);
      for (const [name, values] of Object.entries(m.chunk.signals)) {
        const s = (live.signals[name] ||= values.map(() => []));
        values.forEach((v, i) => s[i].push(...v));
      }
      const now = performance.now();
      if (now - lastDraw > 250) {
        lastDraw = now;
        result = { time: live.time.slice(), complete: false, signals: Object.entries(live.signals).map(([name, values]) => ({
          name, unit: ports[name.split('.').slice(0, -1).join('.')]?.outputs?.find((p) => p.name === name.split('.').at(-1))?.unit || '1',
          width: values.length, values: values.map((v) => v.slice()) })) };
      }
    });
    const last = await running.finished;
    running = null;
    hooks.doneAt = performance.now();
    if (last.type === 'done') {
      result = last.result;
      hooks.result = last.result;
      status = 'done';
      message = `done in ${last.wall_time.toFixed(2)} s`;
    } else {
      result = last.result;
      hooks.result = last.result;
      runFailure = last.block ? { block: last.block, message: last.message } : null;
      if (last.problems?.length) problems = last.problems.map((p) => (typeof p === 'string' ? { message: p } : p));
      status = `failed: ${last.message}`;
    }
    rebuild();
  }

  function plotted(ms) {
    hooks.scopeMs = ms;
    if (hooks.doneAt && status === 'done') hooks.scopeAt = performance.now();
  }

  async function loadControllerInfo() {
    const spec = selectedSpec();
    const name = spec?.params?.name?.replaceAll('"', '');
    if (!name || controllerInfo[name]) return;
    try { controllerInfo = { ...controllerInfo, [name]: await get('/api/controller', { name }) }; } catch { /* shown by check */ }
  }
  function infoOf(spec) {
    const base = palette?.types?.[spec.type];
    if (spec.type !== 'Controller') return base;
    const name = spec.params?.name?.replaceAll('"', '');
    return controllerInfo[name] ? { ...base, parameters: controllerInfo[name].parameters } : base;
  }

  function keydown(e) {
    if ((e.ctrlKey || e.metaKey) && e.key === 'z') { e.preventDefault(); e.shiftKey ? redo() : undo(); }
    if ((e.ctrlKey || e.metaKey) && e.key === 'y') { e.preventDefault(); redo(); }
    if ((e.ctrlKey || e.metaKey) && e.key === 's') { e.preventDefault(); save(); }
  }

  function showResults(folder) { page = folder; location.hash = folder ? `results=${encodeURIComponent(folder)}` : ''; }

  start().catch((e) => (refusal = e.message));
</script>

<svelte:window onkeydown={keydown} onhashchange={() => (page = location.hash.startsWith('#results=') ? decodeURIComponent(location.hash.slice(9)) : '')} />

{#if page}
  <Results folder={page} onclose={() => showResults('')} />
{:else}
  <div class="studio">
    <header class="toolbar">
      <strong>nnpid-cosim studio</strong>
      <select aria-label="open" data-testid="open" onfocus={refreshFiles} onchange={(e) => e.target.value && open(e.target.value)}>
        <option value="">open…</option>
        {#each files.filter((f) => f.kind === 'diagram') as f (f.path)}<option value={f.path} selected={f.path === path}>{f.path}</option>{/each}
      </select>
      <span class="path" data-testid="path">{path || '(unsaved)'}</span>
      <button data-testid="save" onclick={save}>save</button>
      <button onclick={saveAs}>save as…</button>
      <button data-testid="undo" onclick={undo}>undo</button>
      <button data-testid="redo" onclick={redo}>redo</button>
      <button data-testid="layout" onclick={autoLayout}>lay out</button>
      <select data-testid="mode" bind:value={mode} aria-label="run mode">
        <option value="normal">normal</option>
        <option value="accelerated">accelerated</option>
      </select>
      <button data-testid="run" onclick={run}>{running ? 'stop' : 'run'}</button>
      <span class="status" data-testid="status" class:failed={status.startsWith('failed')}>{status}</span>
      <button onclick={() => exportAs('svg')} data-testid="export-svg">SVG</button>
      <button onclick={() => exportAs('ssp')} data-testid="export-ssp">SSP</button>
      <select aria-label="results" data-testid="results-open" onfocus={refreshFiles} onchange={(e) => e.target.value && showResults(e.target.value)}>
        <option value="">results…</option>
        {#each files.filter((f) => f.kind === 'results') as f (f.path)}<option value={f.path}>{f.path}</option>{/each}
      </select>
    </header>
    <div class="body">
      <div class="side-left">
        <Palette {palette} onadd={(t) => addBlock(t)} onhelp={() => {}} />
        {#if files.some((f) => f.kind === 'fmu')}
          <aside class="fmus"><h3>FMUs in the workspace</h3>
            {#each files.filter((f) => f.kind === 'fmu') as f (f.path)}
              <div class="entry" role="button" tabindex="0" data-testid={`fmu-${f.path}`} onclick={() => addFmu(f.path)} onkeydown={(e) => e.key === 'Enter' && addFmu(f.path)}>{f.path}</div>
            {/each}
          </aside>
        {/if}
      </div>
      <div class="center">
        {#if level.length}
          <nav class="crumbs">
            <button onclick={() => { level = []; selected = null; rebuild(); }}>top</button>
            {#each level as name, i}
              / <button onclick={() => { level = level.slice(0, i + 1); rebuild(); }}>{name}</button>
            {/each}
            <button data-testid="close-subsystem" onclick={() => { level = level.slice(0, -1); selected = null; rebuild(); }}>close</button>
          </nav>
        {/if}
        {#if refusal}<div class="error" data-testid="error">{refusal}<button onclick={() => (refusal = '')}>×</button></div>{/if}
        <div class="canvas" bind:this={canvas} ondragover={(e) => e.preventDefault()} ondrop={drop} role="application">
          <SvelteFlow
            bind:nodes
            bind:edges
            bind:viewport
            {nodeTypes}
            fitView
            minZoom={0.1}
            onbeforeconnect={connect}
            onbeforedelete={beforeDelete}
            onnodedragstop={dragStop}
            onnodeclick={({ node }) => { selected = prefixOf(level) + node.id; loadControllerInfo(); }}
            onpaneclick={() => (selected = null)}
            deleteKey={['Delete', 'Backspace']}
          >
            <Background />
            <Controls />
            <MiniMap />
            <FlowHooks onready={(f) => (flow = f)} />
          </SvelteFlow>
        </div>
        <footer class="message">{message}
          {#if problems.length}<span class="warn">{problems.length} problem{problems.length > 1 ? 's' : ''}: {problems[0].message}</span>{/if}
        </footer>
        {#if result}<Scope {result} title={status === 'running' ? 'scope (running)' : 'scope'} onplotted={plotted} />{/if}
      </div>
      <div class="side-right">
        {#if selected && selectedSpec()}
          {#key selected}
            <Params name={selected} spec={selectedSpec()} info={infoOf(selectedSpec())} problems={problemsOf(selected)}
              onapply={setParam} ondelete={deleteSelected} onrename={renameBlock} />
          {/key}
        {:else if doc}
          <section class="params">
            <h2>diagram</h2>
            <label for="description">description</label>
            <input id="description" value={doc.description} onchange={(e) => edit((d) => (d.description = e.target.value))} />
            {#each ['step', 't0', 't_end', 'record', 'mode'] as key}
              <label for={`run-${key}`}>[run] {key}{key === 'step' || key === 't0' || key === 't_end' ? ' [s]' : ''}</label>
              <input id={`run-${key}`} data-testid={`run-${key}`} value={doc.run?.[key] ?? ''}
                onchange={(e) => edit((d) => { if (e.target.value.trim()) d.run[key] = e.target.value.trim(); else delete d.run[key]; },
                  (c) => (c.loaded ? '' : c.problems[0]?.message))} />
            {/each}
            <p class="hint">Drag blocks from the palette, wire an output to an input, double-click a subsystem to open it. Ctrl-Z / Ctrl-Y undo and redo, Ctrl-S saves.</p>
          </section>
        {/if}
      </div>
    </div>
  </div>
{/if}

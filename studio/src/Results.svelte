<script>
  // The results page: a `reproduce` output folder: report.md rendered, Table 1, the claims,
  // the figures; a trace is plotted when asked for.
  import { marked } from 'marked';
  import { get, fileUrl } from './api.js';
  import Scope from './Scope.svelte';

  let { folder, onclose } = $props();
  let data = $state(null);
  let error = $state('');
  let trace = $state.raw(null);
  let traceName = $state('');

  $effect(() => {
    error = '';
    get('/api/results', { path: folder }).then((d) => (data = d)).catch((e) => (error = e.message));
  });
  async function plot(path) {
    traceName = path;
    try { trace = await get('/api/trace', { path }); } catch (e) { error = e.message; }
  }
  // report.md names its figures relative to the folder: serve them through /api/file
  function render(text) {
    const html = marked.parse(text || '');
    return html.replace(/src="(?!https?:|\/)([^"]+)"/g, (_, p) => `src="${fileUrl(`${folder}/${p}`)}"`);
  }
</script>

<main class="results" data-testid="results">
  <header><button onclick={onclose}>back to the canvas</button> <h1>{folder}</h1></header>
  {#if error}<p class="error" data-testid="error">{error}</p>{/if}
  {#if data}
    {#each ['table1.md', 'claims.md', 'report.md'] as name}
      {#if data.texts[name]}
        <details open={name !== 'report.md'}><summary>{name}</summary>
          <article class="markdown" data-testid={`results-${name}`}>{@html render(data.texts[name])}</article>
        </details>
      {/if}
    {/each}
    <details><summary>figures ({data.figures.length})</summary>
      <div class="figures">{#each data.figures as f}<figure><img src={fileUrl(f)} alt={f} /><figcaption>{f}</figcaption></figure>{/each}</div>
    </details>
    <details open><summary>traces ({data.traces.length})</summary>
      <ul class="traces">{#each data.traces as t}<li><button onclick={() => plot(t)}>plot</button> {t}</li>{/each}</ul>
    </details>
    {#if trace}<Scope result={trace} title={traceName} />{/if}
  {/if}
</main>

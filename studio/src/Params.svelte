<script>
  // The parameter form of the selected block: each parameter's TOML value, with its default,
  // unit and range as the block's docstring says them, and the block's help.
  let { name, spec, info, problems, onapply, ondelete, onrename } = $props();
  let values = $state({});
  let newName = $state('');
  $effect(() => {
    values = { ...(spec?.params || {}) };
    newName = name;
  });
  let params = $derived(info?.parameters || []);
  let extra = $derived(Object.keys(spec?.params || {}).filter((k) => !params.some((p) => p.name === k)));

  function apply(key) {
    const text = (values[key] ?? '').trim();
    onapply(key, text === '' ? null : text);
  }
</script>

<section class="params" data-testid="params">
  <h2>{name} <small>{spec.type}</small></h2>
  <label class="rename">name <input bind:value={newName} data-testid="block-name" onchange={() => onrename(newName)} /></label>
  {#if problems.length}
    <ul class="problems">{#each problems as p}<li>{p}</li>{/each}</ul>
  {/if}
  {#each params as p (p.name)}
    <div class="param">
      <label for={`param-${p.name}`}>{p.name}{p.required ? ' *' : ''}
        {#if p.unit}<span class="unit">[{p.unit}]</span>{/if}
      </label>
      <input
        id={`param-${p.name}`}
        data-testid={`param-${p.name}`}
        placeholder={p.default ?? (p.required ? 'required' : 'default')}
        bind:value={values[p.name]}
        onchange={() => apply(p.name)}
      />
      <div class="meta">
        default <code>{p.default ?? '—'}</code>
        {#if p.range}· range <code>{p.range}</code>{/if}
        {#if p.annotation}· <em>{p.annotation}</em>{/if}
      </div>
      {#if p.description}<div class="desc">{p.description}</div>{/if}
    </div>
  {/each}
  {#each extra as key (key)}
    <div class="param"><label for={`param-${key}`}>{key}</label>
      <input id={`param-${key}`} data-testid={`param-${key}`} bind:value={values[key]} onchange={() => apply(key)} />
    </div>
  {/each}
  <button class="danger" data-testid="delete-block" onclick={ondelete}>delete block</button>
  {#if info?.help}
    <details open>
      <summary>help</summary>
      <p>{info.help.summary}</p>
      {#if info.help.ports}<h4>Ports</h4><pre>{info.help.ports}</pre>{/if}
      {#if info.help.states_maths}<h4>States, maths</h4><pre>{info.help.states_maths}</pre>{/if}
    </details>
  {/if}
</section>

<script>
  // The block palette: every registered type, grouped as nnpid_cosim.blocks groups them.
  // Drag an entry onto the canvas, or click it to add the block; hover for its help.
  let { palette, onadd, onhelp } = $props();
  let filter = $state('');
  const shown = (t) => !filter || t.toLowerCase().includes(filter.toLowerCase());
</script>

<aside class="palette">
  <input placeholder="filter blocks" bind:value={filter} aria-label="filter blocks" />
  {#each palette?.groups || [] as group (group.key)}
    {#if group.types.some(shown)}
      <h3 title={group.label}>{group.label}</h3>
      {#each group.types.filter(shown) as type (type)}
        <div
          class="entry"
          class:broken={palette.types[type].error}
          data-testid={`palette-${type}`}
          draggable="true"
          role="button"
          tabindex="0"
          title={palette.types[type].help?.summary || palette.types[type].error}
          ondragstart={(e) => e.dataTransfer.setData('application/x-nnpid-block', type)}
          onclick={() => onadd(type)}
          onkeydown={(e) => e.key === 'Enter' && onadd(type)}
          onmouseenter={() => onhelp(type)}
        >{type}</div>
      {/each}
    {/if}
  {/each}
</aside>

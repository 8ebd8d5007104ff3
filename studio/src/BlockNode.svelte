<script>
  // One block on the canvas: its name and type, input ports on the left, outputs on the right.
  import { Handle, Position } from '@xyflow/svelte';

  let { data, selected } = $props();
  let inputs = $derived(data.ports?.inputs || []);
  let outputs = $derived(data.ports?.outputs || []);
  let rows = $derived(Math.max(inputs.length, outputs.length, 1));
  let trouble = $derived(data.problems?.length ? data.problems.join('\n') : '');
  const top = (i) => 38 + 20 * i + 10;
</script>

<div
  class="block"
  class:selected
  class:warned={trouble && !data.failed}
  class:failed={data.failed}
  class:subsystem={data.type === 'Subsystem'}
  data-testid={`block-${data.full}`}
  title={trouble || data.summary || ''}
  style={`height: ${38 + 20 * rows}px`}
  ondblclick={() => data.type === 'Subsystem' && data.onopen?.(data.name)}
  role="group"
>
  <div class="head">
    <span class="name">{data.name}</span>
    <span class="type">{data.type === 'Controller' ? data.controller || 'Controller' : data.type}</span>
  </div>
  {#each inputs as p, i (p.name)}
    <Handle
      type="target"
      position={Position.Left}
      id={p.name}
      style={`top: ${top(i)}px`}
      data-testid={`port-${data.full}.${p.name}`}
      title={`${p.name} [${p.width}] ${p.unit || '1'}`}
    />
    <span class="port in" style={`top: ${top(i) - 8}px`}>{p.name}<small> {p.unit}</small></span>
  {/each}
  {#each outputs as p, i (p.name)}
    <Handle
      type="source"
      position={Position.Right}
      id={p.name}
      style={`top: ${top(i)}px`}
      data-testid={`port-${data.full}.${p.name}`}
      title={`${p.name} [${p.width}] ${p.unit || '1'}`}
    />
    <span class="port out" style={`top: ${top(i) - 8}px`}><small>{p.unit} </small>{p.name}</span>
  {/each}
  {#if data.type === 'Subsystem'}
    <button class="open" onclick={() => data.onopen?.(data.name)} data-testid={`open-${data.full}`}>open</button>
  {/if}
  {#if data.failed}
    <div class="fail" data-testid={`failure-${data.full}`}>{data.failed}</div>
  {/if}
</div>

<script>
  // Inside <SvelteFlow>: hands the flow's fitView and screen-to-canvas conversion to the app.
  import { useSvelteFlow } from '@xyflow/svelte';

  let { onready } = $props();
  const flow = useSvelteFlow();
  $effect(() => {
    onready({ fitView: (o) => flow.fitView(o), toFlow: (p) => flow.screenToFlowPosition(p) });
  });
</script>

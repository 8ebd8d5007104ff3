<script>
  // A scope: any logged signal of a run over time, in deg or rad, zoomed by dragging (uPlot;
  // double-click to zoom out). data-testid="scope" lists the plotted signals.
  import uPlot from 'uplot';
  import 'uplot/dist/uPlot.min.css';

  let { result, title = 'scope', onplotted = () => {} } = $props();
  let degrees = $state(true);
  let chosen = $state(null); // null: the default choice
  let box;
  let plot = null;

  const COLORS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];
  let elements = $derived(
    (result?.signals || []).flatMap((s) =>
      s.values.map((_, i) => ({ key: s.width > 1 ? `${s.name}[${i + 1}]` : s.name, signal: s, i })),
    ),
  );
  let defaults = $derived.by(() => {
    const angles = elements.filter((e) => e.signal.unit === 'rad');
    return (angles.length ? angles : elements).slice(0, 8).map((e) => e.key);
  });
  let plotted = $derived((chosen ?? defaults).filter((k) => elements.some((e) => e.key === k)));

  function unitOf(signal) {
    if (!degrees) return signal.unit;
    return { rad: 'deg', 'rad/s': 'deg/s', 'rad/s^2': 'deg/s^2' }[signal.unit] ?? signal.unit;
  }
  function factor(signal) {
    return degrees && signal.unit.startsWith('rad') ? 180 / Math.PI : 1;
  }
  function toggle(key) {
    const now = new Set(plotted);
    now.has(key) ? now.delete(key) : now.add(key);
    chosen = elements.map((e) => e.key).filter((k) => now.has(k));
  }

  $effect(() => {
    const shown = elements.filter((e) => plotted.includes(e.key));
    if (!box || !result) return;
    const t0 = performance.now();
    const data = [result.time, ...shown.map((e) => {
      const f = factor(e.signal);
      return f === 1 ? e.signal.values[e.i] : e.signal.values[e.i].map((v) => (v === null ? null : v * f));
    })];
    const series = [{ label: 't (s)' }, ...shown.map((e, j) => ({
      label: `${e.key} (${unitOf(e.signal)})`, stroke: COLORS[j % COLORS.length], width: 1.5,
    }))];
    plot?.destroy();
    plot = new uPlot({ width: Math.max(box.clientWidth, 300), height: 240, series,
      scales: { x: { time: false } }, axes: [{ label: 't (s)' }, {}] }, data, box);
    onplotted(performance.now() - t0);
    return () => { plot?.destroy(); plot = null; };
  });
</script>

<section class="scope">
  <header>
    <strong>{title}</strong>
    <label><input type="checkbox" bind:checked={degrees} data-testid="degrees" /> deg</label>
    <span class="names" data-testid="scope">{plotted.join(', ')}</span>
  </header>
  <div class="plot" bind:this={box}></div>
  <details>
    <summary>signals</summary>
    <div class="choices">
      {#each elements as e (e.key)}
        <label><input type="checkbox" checked={plotted.includes(e.key)} onchange={() => toggle(e.key)} />{e.key}</label>
      {/each}
    </div>
  </details>
</section>

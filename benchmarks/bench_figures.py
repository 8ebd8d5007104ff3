"""The time to write a campaign's figures, before and after, on a stored reproduce output.

Redraws the figures of ``--out`` (a ``nnpid-cosim reproduce`` output folder: ``run.json``,
``metrics.csv`` and the first seed's ``traces/``), as
:func:`nnpid_cosim.experiments.report.write_outputs` does: per scenario the angles, errors
and drive commands, the learning curves and the learned gains, each PNG and PDF, into a
temporary folder. The learned gains come from runs of the learners (made once, before the
timing, and drawn from memory in both cases: the runs are not figure writing).

* ``before``: the figure module of git revision ``--before`` (default: the last commit
  before the fast figures), loaded from ``git show``, drawing one figure after the other
  in this process from the traces read here;
* ``after``: :func:`nnpid_cosim.experiments.report_figures.write_figures` in this process
  (``jobs=1``: its CPU time compares with ``before``'s) and with ``--jobs`` worker processes
  (each reads its traces; the worker start-up included; their CPU time is not counted).

Each is timed as wall-clock time and as the CPU time of this process (user + system;
the workers of ``after`` are not in it); the trace reading is included in both. The load
average is printed with the machine and at the end: on the shared machine the wall time
also counts the waits for a core.

Usage::

    python benchmarks/bench_figures.py --out /path/to/reproduce-output [--jobs 2]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_description  # noqa: E402

#: The last commit before the envelope decimation, the fixed ticks and the figure workers.
BEFORE = "5b50aae"
REPO = Path(__file__).parents[1]


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _module_at(revision: str, folder: Path):
    """``analysis/figures.py`` of ``revision`` as a module of ``nnpid_cosim.analysis``."""
    text = subprocess.run(["git", "-C", str(REPO), "show", f"{revision}:analysis/figures.py"],
                          capture_output=True, text=True, check=True).stdout  # fmt: skip
    path = folder / "figures_before.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("nnpid_cosim.analysis._figures_before", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _campaign(root: Path) -> dict:
    """The scenarios, the first seed's trace files, the rows and the gains of ``root``."""
    from nnpid_cosim.experiments import report
    from nnpid_cosim.experiments.report_figures import _gains
    from nnpid_cosim.experiments.run_record import event_times

    run = json.loads((root / "run.json").read_text())
    seed, scenarios = run["seeds"][0], list(run["scenarios"])
    files = {}
    for name in scenarios:
        found = {c: root / "traces" / f"{name}_{c}_seed{seed}.csv" for c in run["controllers"]}
        files[name] = {c: str(p) for c, p in found.items() if p.exists()}
    learners = [c for c in run["controllers"] if c in report._LEARNERS]
    t_end = float(run["t_end_s"])
    gains = _gains(report.GAINS_SCENARIO, learners, seed, run["plant"], run.get("fmu"), t_end)
    rows = report.load_metrics(root / "metrics.csv")
    names = {"learning": report.LEARNING_SCENARIO, "gains_scenario": report.GAINS_SCENARIO}
    return {"files": files, "events": event_times(scenarios), "rows": rows, "gains": gains,
            **names}  # fmt: skip


def _before(module, campaign: dict, out: Path) -> int:
    from nnpid_cosim.traces import read_trace

    written = []
    for name, files in campaign["files"].items():
        traces = {c: read_trace(p) for c, p in files.items()}
        event = campaign["events"].get(name)
        written += module.save_scenario_figures(traces, out, scenario=name, disturbance_time=event)
    fig = module.learning_curve_figure(list(campaign["rows"]), scenario=campaign["learning"])
    written += module.save_figure(fig, out / f"{campaign['learning']}_learning")
    if campaign["gains"]:
        fig = module.gains_figure(campaign["gains"], scenario=campaign["gains_scenario"])
        written += module.save_figure(fig, out / "gains")
    return len(written)


def _after(campaign: dict, out: Path, jobs: int) -> int:
    from nnpid_cosim.experiments.report_figures import FigureJob, write_figures

    work = [FigureJob("scenario", name, str(out), trace_files=files,
                      disturbance_time=campaign["events"].get(name))
            for name, files in campaign["files"].items()]  # fmt: skip
    work.append(FigureJob("learning", campaign["learning"], str(out), rows=campaign["rows"]))
    work.append(FigureJob("gains", campaign["gains_scenario"], str(out), gains=campaign["gains"]))
    written, failures = write_figures(work, workers=jobs)
    if failures:
        raise RuntimeError(f"figures failed: {failures}")
    return len(written)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="a reproduce output folder")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--before", default=BEFORE, help="git revision of the old figures")
    parser.add_argument("--skip-before", action="store_true")
    args = parser.parse_args()
    print(machine_description(), f"; load average {os.getloadavg()[0]:.1f}")
    campaign = _campaign(args.out)
    n_traces = sum(len(f) for f in campaign["files"].values())
    print(f"{args.out}: {len(campaign['files'])} scenarios, {n_traces} traces of the first seed")
    with tempfile.TemporaryDirectory() as folder:
        cases = {}
        if not args.skip_before:
            module = _module_at(args.before, Path(folder))
            cases[f"before ({args.before}, serial)"] = lambda out: _before(module, campaign, out)
        cases["after (jobs=1)"] = lambda out: _after(campaign, out, 1)
        if args.jobs > 1:
            cases[f"after (jobs={args.jobs})"] = lambda out: _after(campaign, out, args.jobs)
        for label, case in cases.items():
            out = Path(folder) / label.replace(" ", "_")
            out.mkdir()
            wall, cpu = time.perf_counter(), _cpu()
            count = case(out)
            wall, cpu = time.perf_counter() - wall, _cpu() - cpu
            print(f"{label:28s} {count:3d} files  wall {wall:6.1f} s  CPU here {cpu:6.1f} s")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()

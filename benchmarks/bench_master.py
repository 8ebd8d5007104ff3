"""Benchmark of the co-simulation master.

1. Master overhead per block per step (us): a chain of pass-through blocks that do no work,
   for several chain lengths, with and without a ``step`` method.
2. A 5 s, 1 kHz PID loop around a plant, run by the master and by python-control's
   ``input_output_response`` on the equivalent all-discrete loop (``control.interconnect`` of
   discrete systems), timed in the same run; the two trajectories are checked to agree:
   a. the linear plant (one arm joint, python-control, exact ZOH) with a Python PID;
   b. the nonlinear CasADi arm (``ArmPlantBlock`` / ``ArmPlant.step``) with the project's
      PID controller (``nnpid_cosim.controllers.PID``, paper gains; its ``as_iosys`` bridge
      on the python-control side), with the compiled law (the default) and with the same law
      in CasADi's virtual machine (``backend="casadi"``, the fallback without a C compiler);
   c. the loop of b. run by the master in accelerated mode (``Diagram.run(...,
      mode="accelerated")``: the whole diagram's step fused into one CasADi function, the
      5 s one compiled C loop). Its build and gcc compile (in a fresh cache folder holding
      the blocks' own libraries, so the compiler really runs for the fused loop) is timed
      once and reported apart; the per-run figures exclude it (the compiled loop is
      reused, as by every later run of the same diagram).
3. NNPID-AC (registered, seed 100) around the arm for 5 s, normal against accelerated mode
   (the same trajectory; its compile time reported apart), the accelerated loop built both
   ways: ``compile="modular"`` (the default: the fused step calls the arm's and the law's
   cached libraries) and ``compile="inline"`` (their code compiled into the fused source).

4. ``Diagram.run_batch``: N runs of 3. (seeds 100.., one structure) in one call of the
   compiled loop, with ``jobs=1`` and ``jobs=2`` threads: runs per second of wall time and
   per CPU-second (the process's CPU time, both threads), against N ``Diagram.run`` calls in
   normal mode; every batch result is checked bit for bit against its single run.

Per-controller step costs and 5 s closed loops are in ``bench_controllers.py``.

Times are wall-clock and CPU (``time.process_time``: the process's own CPU time, what the
run costs when the machine is idle; on a shared machine the wall time also counts the waits
for a core); both are the best of ``--repeat`` runs, and the ratios are given for both.

Run:  python benchmarks/bench_master.py [--repeat 3] [--quick] [--batch 20] [--batch-only]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import control
import numpy as np

from nnpid_cosim.blocks import Constant
from nnpid_cosim.diagram import Diagram

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_description  # noqa: E402
from master_loops import (  # noqa: E402
    T_END,
    H,
    Pass,
    PassWithStep,
    Stub,
    arm_diagram,
    arm_master,
    arm_python_control,
    linear_master,
    linear_python_control,
)


def best_of(repeat: int, fn: Callable[[], object]) -> tuple[float, object]:
    """Smallest wall time (s) of ``repeat`` calls, and the last result."""
    wall, _, out = best_wall_cpu(repeat, fn)
    return wall, out


def best_wall_cpu(repeat: int, fn: Callable[[], object]) -> tuple[float, float, object]:
    """Smallest wall and smallest CPU time (s) of ``repeat`` calls, and the last result."""
    wall = cpu = float("inf")
    out = None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return wall, cpu, out


# --------------------------------------------------------------------------- overhead


def overhead(n_blocks: int, cls: type, steps: int, repeat: int) -> float:
    """Master time per block per step (us) for a chain of ``n_blocks`` + 1 source."""
    d = Diagram(step=H)
    d.add("src", Constant(1.0))
    prev = "src.y"
    for i in range(n_blocks):
        d.add(f"b{i}", cls())
        d.connect(prev, f"b{i}.u")
        prev = f"b{i}.y"
    _, cpu, _ = best_wall_cpu(repeat, lambda: d.run(steps * H, mode="normal"))
    return cpu / steps / (n_blocks + 1) * 1e6


#: build figures of the accelerated loops: label -> (first run s, last_build())
BUILDS: dict[str, tuple[float, dict]] = {}


def accelerated(d: Diagram, label: str, compile: str = "modular") -> Callable[[], np.ndarray]:
    """Build and compile the accelerated loop of ``d`` once, in a fresh cache folder that
    holds the blocks' own libraries (copied from the cache: gcc really runs, for the fused
    loop only), recording the time in :data:`BUILDS`; return the (timed) run."""
    import shutil

    from nnpid_cosim.diagram import accelerate
    from nnpid_cosim.plants.compiled import cache_dir

    d.run(T_END, mode="normal")  # the blocks' libraries, in the cache
    old = os.environ.get("NNPID_COSIM_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        for lib in cache_dir().glob("*.so"):
            if not lib.name.startswith("nnpid_accel_"):
                shutil.copy2(lib, tmp)
        os.environ["NNPID_COSIM_CACHE"] = tmp
        try:
            start, cpu = time.perf_counter(), _children_cpu()
            d.run(T_END, mode="accelerated", compile=compile)
            wall, gcc_cpu = time.perf_counter() - start, _children_cpu() - cpu
            BUILDS[label] = (wall, {**accelerate.last_build(), "gcc_cpu": gcc_cpu})
        finally:
            if old is None:
                del os.environ["NNPID_COSIM_CACHE"]
            else:
                os.environ["NNPID_COSIM_CACHE"] = old
            # the loop's library was in the deleted folder: the next run loads it again
            accelerate._LOOPS.clear()
    d.run(T_END, mode="accelerated", compile=compile)  # into the real cache (untimed)
    return lambda: d.run(T_END, mode="accelerated", compile=compile)["arm.q"]


def _children_cpu() -> float:
    """CPU time (s) of the finished child processes (gcc)."""
    usage = os.times()
    return usage.children_user + usage.children_system


def print_build(label: str) -> None:
    first, info = BUILDS[label]
    print(
        f"    (not in the figures above: the first run {first:.2f} s wall, of which building "
        f"the CasADi step {info['build']:.3f} s, generating its C {info['generate']:.2f} s, "
        f"gcc {info['compile']:.2f} s wall, {info['gcc_cpu']:.2f} s CPU; cached on disk and "
        "in the process after that)"
    )


def nnpid_ac_modes(repeat: int) -> None:
    """NNPID-AC around the arm, 5 s: normal against accelerated mode (CPU and wall)."""
    from nnpid_cosim.blocks.controller import Controller

    d = arm_diagram(Controller("nnpid-ac", seed=100))
    d.run(T_END, mode="normal")  # warm-up
    run_modular = accelerated(d, "nnpid-ac", "modular")
    run_inline = accelerated(d, "nnpid-ac inline", "inline")
    t_n, c_n, y_n = best_wall_cpu(repeat, lambda: d.run(T_END, mode="normal")["arm.q"])
    # modular and inline alternated, so that both see the same load
    t_a = c_a = t_i = c_i = float("inf")
    for _ in range(repeat):
        w, c, y_a = best_wall_cpu(1, run_modular)
        t_a, c_a = min(t_a, w), min(c_a, c)
        w, c, y_i = best_wall_cpu(1, run_inline)
        t_i, c_i = min(t_i, w), min(c_i, c)
    same = np.array_equal(y_n, y_a) and np.array_equal(y_n, y_i)
    steps = T_END / H
    print(f"NNPID-AC (seed 100) around the arm, {T_END:g} s  (bit-identical: {same})")
    for name, t, c in (("normal mode", t_n, c_n), ("accelerated, modular", t_a, c_a),
                       ("accelerated, inline", t_i, c_i)):  # fmt: skip
        print(
            f"    {name:22s} wall {t:6.3f} s ({t / steps * 1e6:5.1f} us/step)  "
            f"CPU {c:6.3f} s ({c / steps * 1e6:5.1f} us/step)"
        )
    print(f"    normal / modular       wall {t_n / t_a:5.1f}x{'':18s}CPU {c_n / c_a:5.1f}x")
    print(f"    modular / inline       CPU {c_a / c_i:5.2f} (per step; 1.20 is the limit)")
    print("  modular build:")
    print_build("nnpid-ac")
    print("  inline build:")
    print_build("nnpid-ac inline")


def batch_throughput(n_runs: int, repeat: int) -> None:
    """NNPID-AC around the arm, ``n_runs`` seeds of 5 s: run_batch against normal runs."""
    from nnpid_cosim.blocks.controller import Controller

    d = arm_diagram(Controller("nnpid-ac", seed=100))
    variants = [{"ctl.seed": 100 + i} for i in range(n_runs)]
    d.run_batch(T_END, variants[:2])  # the loop compiled or loaded, the libraries loaded
    print(f"run_batch: {n_runs} runs of NNPID-AC (seeds 100-{99 + n_runs}) around the arm, "
          f"{T_END:g} s each")  # fmt: skip
    results = {}
    for jobs in (1, 2):
        wall, cpu, out = best_wall_cpu(repeat, lambda j=jobs: d.run_batch(T_END, variants, jobs=j))
        results[jobs] = out
        print(f"    run_batch jobs={jobs}        wall {wall:6.2f} s ({n_runs / wall:5.1f} runs/s)  "
              f"CPU {cpu:6.2f} s ({n_runs / cpu:5.1f} runs per CPU-s)")  # fmt: skip
    singles = []

    def normal_runs():
        singles.clear()
        for v in variants:
            undo = d.apply(v)
            singles.append(d.run(T_END, mode="normal"))
            d.apply(undo)

    wall, cpu, _ = best_wall_cpu(1, normal_runs)
    print(f"    normal mode, one by one  wall {wall:6.2f} s ({n_runs / wall:5.1f} runs/s)  "
          f"CPU {cpu:6.2f} s ({n_runs / cpu:5.1f} runs per CPU-s)")  # fmt: skip
    same = all(
        np.array_equal(a["arm.q"], b["arm.q"]) and np.array_equal(a["ctl.u"], b["ctl.u"])
        for jobs in (1, 2) for a, b in zip(results[jobs], singles, strict=True)
    )  # fmt: skip
    print(f"    every batch run bit-identical to its normal run: {same}")


def arm_master_stubs(repeat: int) -> float:
    """Time (s) of the arm diagram's run with costless stand-ins: the master's own cost."""
    d = Diagram(step=H)
    d.add("ref", Constant(np.zeros(4)))
    d.add("ctl", Stub({"r": 4, "y": 4}, {"u": 4}, True))
    d.add("arm", Stub({"u": 4, "tau_d": 4}, {"q": 4, "qd": 4, "i": 4}, False))
    d.add("tau", Constant(np.zeros(4)))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return best_wall_cpu(repeat, lambda: d.run(T_END, mode="normal"))[1]


def arm_block_costs(repeat: int) -> tuple[float, float, float]:
    """CPU time (s) of 5000 bare ``ArmPlant.step`` calls, of 5000 calls of its compiled C
    function alone and of 5000 controller updates."""
    from nnpid_cosim.controllers import PID as ArmPID
    from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmPlant

    plant = ArmPlant(h=H)
    ctl = ArmPID()
    n = round(T_END / H)
    u, tau = np.full(4, 0.5), np.zeros(4)

    def plant_only():
        x = plant.initial_state(Q0_HANGING)
        for _ in range(n):
            x = plant.step(x, u, tau)

    r = {"r": np.array(Q_REF, dtype=float), "y": np.array(Q0_HANGING, dtype=float)}
    for v in r.values():  # the master hands read-only views
        v.flags.writeable = False

    def controller_only():
        ctl.initialize(0.0)
        for k in range(n):
            ctl.outputs(k * H, r)
            ctl.step(k * H, H, r)

    c_function = plant._step.evaluate

    def c_only():
        for _ in range(n):
            c_function()

    return tuple(best_wall_cpu(repeat, f)[1] for f in (plant_only, c_only, controller_only))


def compare(
    label: str, master: Callable, reference: Callable, repeat: int, name: str = "master"
) -> tuple[float, float]:
    """Build both loops (untimed), then time the runs and check that they agree; return
    the CPU and wall ratios (reference / master)."""
    setup = time.perf_counter()
    run_master = master()
    run_reference = reference()
    setup = time.perf_counter() - setup
    run_master()  # warm-up (first-step plant build, caches)
    t_m, c_m, y_m = best_wall_cpu(repeat, run_master)
    t_r, c_r, y_r = best_wall_cpu(max(1, repeat // 2), run_reference)
    err = float(np.max(np.abs(np.asarray(y_m) - np.asarray(y_r))))
    steps = T_END / H
    print(f"{label}  (max|diff| {err:.1e}; setup {setup:.2f} s, untimed)")
    print(
        f"    {name:22s} wall {t_m:6.3f} s ({t_m / steps * 1e6:5.1f} us/step)  "
        f"CPU {c_m:6.3f} s ({c_m / steps * 1e6:5.1f} us/step)"
    )
    print(
        f"    input_output_response  wall {t_r:6.3f} s ({t_r / steps * 1e6:5.1f} us/step)  "
        f"CPU {c_r:6.3f} s ({c_r / steps * 1e6:5.1f} us/step)"
    )
    print(f"    ratio                  wall {t_r / t_m:5.1f}x{'':18s}CPU {c_r / c_m:5.1f}x")
    return c_r / c_m, t_r / t_m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    parser.add_argument("--quick", action="store_true", help="overhead and linear loop only")
    parser.add_argument("--batch", type=int, default=20, help="runs in the batch (default 20)")
    parser.add_argument("--batch-only", action="store_true", help="part 4 only")
    args = parser.parse_args()
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"{machine_description()}, control {control.__version__}; load average {load}")
    print()
    if args.batch_only:
        batch_throughput(args.batch, args.repeat)
        load = " ".join(f"{v:.2f}" for v in os.getloadavg())
        print(f"load average after: {load}")
        return
    print("master overhead per block per step (us CPU), chain of pass-through blocks, 5000 steps")
    for n in (1, 10, 50):
        a = overhead(n, Pass, 5000, args.repeat)
        b = overhead(n, PassWithStep, 5000, args.repeat)
        print(f"  {n + 1:3d} blocks: {a:5.2f} us (outputs only)   {b:5.2f} us (outputs + step)")
    print()
    print(f"PID loop, {T_END:g} s at {1 / H:g} Hz ({round(T_END / H)} steps), best of runs")
    compare("linear joint (python-control plant)", linear_master, linear_python_control,
            args.repeat)  # fmt: skip
    if not args.quick:
        compare("nonlinear arm (CasADi ArmPlant, paper PID)", arm_master, arm_python_control,
                args.repeat)  # fmt: skip
        compare("  the same with the PID law in CasADi's VM", lambda: arm_master("casadi"),
                lambda: arm_python_control("casadi"), args.repeat)  # fmt: skip
        t_plant, t_c, t_ctl = arm_block_costs(args.repeat)
        steps = T_END / H
        t_stub = arm_master_stubs(args.repeat)
        print(
            f"  breakdown per step (CPU): ArmPlant.step {t_plant / steps * 1e6:.1f} us (its C "
            f"function {t_c / steps * 1e6:.1f} us) and PID outputs+step "
            f"{t_ctl / steps * 1e6:.1f} us, called bare (both loops pay them, python-control "
            f"evaluates the PID law twice per step); the master on the same diagram with "
            f"costless blocks {t_stub / steps * 1e6:.1f} us"
        )
        cpu, wall = compare(
            "  the same in accelerated mode (one compiled C loop)",
            lambda: accelerated(arm_diagram(), "pid"), arm_python_control, args.repeat,
            name="accelerated master",
        )  # fmt: skip
        print_build("pid")
        verdict = "met" if cpu >= 10 else "not met"
        print(
            f"    10x against input_output_response: {verdict} (CPU {cpu:.1f}x, wall {wall:.1f}x)"
        )
        print()
        nnpid_ac_modes(args.repeat)
        print()
        batch_throughput(args.batch, args.repeat)
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"load average after: {load}")


if __name__ == "__main__":
    main()

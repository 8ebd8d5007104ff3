"""Cost of one 1 ms step of the plant FMU against one analytical plant step in Python.

For each stepping scheme, side by side (microseconds per 1 ms communication step, 4 joints,
payload 2 kg, best of the repeats: the minimum is the figure least disturbed by other
processes, as :mod:`timeit` recommends):

- ``fmpy set+doStep+get``: through fmpy's ``FMU2Slave``: ``setReal`` of the 8 inputs,
  ``doStep``, ``getReal`` of the 12 outputs (what a Python master pays);
- ``fmpy doStep``: the ``doStep`` call alone;
- ``C host``: the same loop from the C program ``fmus/c/c_host.c`` (dlopen, no Python),
  timed inside the program (needs gcc);
- ``ArmPlant compiled`` / ``ArmPlant CasADi VM``: one ``ArmPlant.step`` in Python with the
  same scheme and substeps (the compiled backend compiles and caches its C on first use).

Run:  python benchmarks/bench_fmu.py [--steps 1000] [--repeats 5] [--fmu PATH]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_description  # noqa: E402

from nnpid_cosim.fmus import ensure_fmu  # noqa: E402
from nnpid_cosim.fmus import variables as V  # noqa: E402
from nnpid_cosim.plants import Q0_HANGING, ArmParameters, ArmPlant  # noqa: E402

H = 1e-3
PAYLOAD = 2.0
#: (scheme name, FMU scheme code, substeps)
CASES = [("radau5", 1, 1), ("radau5", 1, 5), ("quasi-static", 2, 1)]
U = np.array([2.0, 4.0, -3.0, 1.5])


def inputs(k: int) -> np.ndarray:
    """Drive commands reversed every 250 steps, no disturbance torque."""
    return np.r_[U if (k // 250) % 2 == 0 else -U, np.zeros(4)]


def fmpy_times(unzipped: Path, scheme: int, substeps: int, steps: int) -> tuple[float, float]:
    """(set+doStep+get, doStep alone) in us per step, one run of ``steps`` steps each."""
    md = fmpy.read_model_description(str(unzipped))
    vr_in = V.value_references(V.INPUT_NAMES)
    vr_out = V.value_references(V.STATE_NAMES)
    results = []
    for only_step in (False, True):
        fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=V.MODEL_IDENTIFIER,
            instanceName="bench",
        )  # fmt: skip
        fmu.instantiate()
        fmu.setReal([V.value_reference("payload")], [PAYLOAD])
        fmu.setInteger(V.value_references(["scheme", "substeps"]), [scheme, substeps])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal(vr_in, list(inputs(0)))
        values = [list(inputs(k)) for k in range(steps)]
        start = time.perf_counter()
        if only_step:
            for k in range(steps):
                fmu.doStep(k * H, H)
        else:
            for k in range(steps):
                fmu.setReal(vr_in, values[k])
                fmu.doStep(k * H, H)
                fmu.getReal(vr_out)
        results.append((time.perf_counter() - start) / steps * 1e6)
        fmu.terminate()
        fmu.freeInstance()
    return results[0], results[1]


def build_c_host(unzipped: Path, folder: Path) -> Path | None:
    """Compile ``fmus/c/c_host.c`` against the FMU's sources; None without gcc."""
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    host = folder / "c_host"
    source = Path(V.__file__).parent / "c" / "c_host.c"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}",
         f"-I{unzipped / 'sources'}", str(source), "-o", str(host), "-ldl"],
        check=True,
    )  # fmt: skip
    return host


def c_host_time(host: Path, unzipped: Path, scheme: int, substeps: int, steps: int) -> float:
    """us per step (set inputs, fmi2DoStep, get outputs) measured inside the C host."""
    stdin = "\n".join(" ".join(repr(float(v)) for v in inputs(k)) for k in range(steps))
    so = unzipped / "binaries" / "linux64" / f"{V.MODEL_IDENTIFIER}.so"
    run = subprocess.run(
        [str(host), str(so), str(PAYLOAD), str(H), str(scheme), str(substeps)],
        input=stdin, capture_output=True, text=True, check=True,
    )  # fmt: skip
    for line in run.stdout.splitlines():
        if line.startswith("us_per_step"):
            return float(line.split()[1])
    raise RuntimeError(f"c_host printed no timing: {run.stdout}")


def plant_time(scheme: str, substeps: int, backend: str, steps: int) -> float:
    """us per ``ArmPlant.step``, one run of ``steps`` steps."""
    plant = ArmPlant(
        ArmParameters(payload=PAYLOAD), scheme=scheme, substeps=substeps, backend=backend
    )
    x = plant.initial_state(Q0_HANGING)
    values = [inputs(k) for k in range(steps)]
    start = time.perf_counter()
    for k in range(steps):
        x = plant.step(x, values[k][:4], values[k][4:])
    return (time.perf_counter() - start) / steps * 1e6


def best_of(repeats: int, timer, *args: object) -> float:  # noqa: ANN001 - a timing function
    """Smallest of ``repeats`` calls of ``timer(*args)`` (us)."""
    return min(timer(*args) for _ in range(repeats))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs (the best is shown)")
    parser.add_argument("--fmu", type=Path, default=None, help="FMU (default: ensure_fmu())")
    args = parser.parse_args(argv)
    fmu_path = ensure_fmu(args.fmu)
    print(f"machine: {machine_description()}; fmpy {fmpy.__version__}")
    print(f"FMU: {fmu_path}")
    print(
        f"one {H * 1e3:g} ms step, 4 joints, payload {PAYLOAD:g} kg; microseconds per step, "
        f"best of {args.repeats} runs x {args.steps} steps"
    )
    header = (
        f"{'scheme':<13}{'substeps':>9}{'fmpy set+doStep+get':>21}{'fmpy doStep':>13}"
        f"{'C host':>9}{'ArmPlant compiled':>19}{'ArmPlant CasADi VM':>20}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = Path(fmpy.extract(str(fmu_path), str(Path(tmp, "fmu"))))
        host = build_c_host(unzipped, Path(tmp))
        for name, code, substeps in CASES:
            fmpy_times(unzipped, code, substeps, 50)  # warm-up (loads the library)
            pairs = [fmpy_times(unzipped, code, substeps, args.steps) for _ in range(args.repeats)]
            full = min(p[0] for p in pairs)
            step_only = min(p[1] for p in pairs)
            c_time = float("nan")
            if host is not None:
                c_time = best_of(3, c_host_time, host, unzipped, code, substeps, args.steps)
            plant_time(name, substeps, "compiled", 10)  # warm-up (compiles on first use)
            compiled = best_of(3, plant_time, name, substeps, "compiled", args.steps)
            vm_steps = max(args.steps // 5, 50)
            vm = best_of(3, plant_time, name, substeps, "casadi", vm_steps)
            print(
                f"{name:<13}{substeps:>9}{full:>21.1f}{step_only:>13.1f}{c_time:>9.1f}"
                f"{compiled:>19.1f}{vm:>20.1f}"
            )


if __name__ == "__main__":
    main()

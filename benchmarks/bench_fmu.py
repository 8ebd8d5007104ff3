"""Cost of one 1 ms step of the FMUs (plant FMI 2 and 3, controllers) against Python.

Microseconds per 1 ms communication step, 4 joints, best of the repeats (the minimum is the
figure least disturbed by other processes, as :mod:`timeit` recommends).

Plant ``RobotArm4.fmu`` (payload 2 kg), for each stepping scheme:

- ``fmpy set+doStep+get``: through fmpy's ``FMU2Slave``: ``setReal`` of the 8 inputs,
  ``doStep``, ``getReal`` of the 12 outputs (what a Python master pays);
- ``fmpy doStep``: the ``doStep`` call alone;
- ``C host``: the same loop from the C program ``fmus/c/c_host.c`` (dlopen, no Python),
  timed inside the program (needs gcc);
- ``FMI 3 fmpy`` / ``FMI 3 C host``: the same through the FMI 3.0 build (``FMU3Slave``,
  arrays);
- ``ArmPlant compiled`` / ``ArmPlant CasADi VM``: one ``ArmPlant.step`` in Python with the
  same scheme and substeps (the compiled backend compiles and caches its C on first use).

Controller FMUs (``pid``, ``nnpid-ac``, seed 100, built for the run): one sample through
fmpy (``setReal`` r, y; ``getReal`` u; ``doStep``), one step of the closed loop controller
FMU + plant FMU in the C host (both FMUs, no Python), and one sample of the Python
controller block (compiled law, ``step_control``).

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
from fmpy.fmi3 import FMU3Slave

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_description  # noqa: E402

from nnpid_cosim.constants import STEP  # noqa: E402
from nnpid_cosim.controllers import make_controller  # noqa: E402
from nnpid_cosim.fmus import build_fmu, ensure_fmu  # noqa: E402
from nnpid_cosim.fmus import variables as V  # noqa: E402
from nnpid_cosim.fmus.controller import controller_recipe  # noqa: E402
from nnpid_cosim.plants import Q0_HANGING, ArmParameters, ArmPlant  # noqa: E402

H = STEP
PAYLOAD = 2.0
Q_REF = np.array([0.7853981633974483, -0.5235987755982988, 1.0471975511965976, 0.5235987755982988])
CONTROLLERS = ("pid", "nnpid-ac")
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
    vr_out = V.value_references(V.MEASURED_NAMES)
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


def build_c_host(folder: Path) -> Path | None:
    """Compile ``fmus/c/c_host.c`` (it reads each FMU's modelDescription.xml); None without gcc."""
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    host = folder / "c_host"
    source = Path(V.__file__).parent / "c" / "c_host.c"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}", str(source),
         "-o", str(host), "-ldl"],
        check=True,
    )  # fmt: skip
    return host


def _us_per_step(run: subprocess.CompletedProcess) -> float:
    for line in run.stdout.splitlines():
        if line.startswith("us_per_step"):
            return float(line.split()[1])
    raise RuntimeError(f"c_host printed no timing: {run.stdout[-500:]}")


def c_host_time(host: Path, unzipped: Path, scheme: int, substeps: int, steps: int) -> float:
    """us per step (set inputs, DoStep, get outputs) measured inside the C host."""
    stdin = "\n".join(" ".join(repr(float(v)) for v in inputs(k)) for k in range(steps))
    run = subprocess.run(
        [str(host), "plant", str(unzipped), str(PAYLOAD), str(H), str(scheme), str(substeps)],
        input=stdin, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return _us_per_step(run)


def c_host_loop_time(host: Path, arm: Path, controller: Path, steps: int) -> float:
    """us per closed-loop step (controller FMU sample + plant FMU step) in the C host."""
    line = " ".join(repr(float(v)) for v in (*Q_REF, 0, 0, 0, 0))
    run = subprocess.run(
        [str(host), "loop", str(arm), str(controller), "0.0", str(H)],
        input="\n".join([line] * steps), capture_output=True, text=True, check=True,
    )  # fmt: skip
    return _us_per_step(run)


def fmpy3_time(unzipped: Path, scheme: int, substeps: int, steps: int) -> float:
    """FMI 3.0 through fmpy's FMU3Slave: set u, tau_d; doStep; get q, qd, i (us per step)."""
    md = fmpy.read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(
        guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=V.MODEL_IDENTIFIER,
        instanceName="bench3",
    )  # fmt: skip
    fmu.instantiate()
    fmu.setFloat64([vr["payload"]], [PAYLOAD])
    fmu.setInt32([vr["scheme"], vr["substeps"]], [scheme, substeps])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    vr_in, vr_out = [vr["u"], vr["tau_d"]], [vr["q"], vr["qd"], vr["i"]]
    values = [list(inputs(k)) for k in range(steps)]
    start = time.perf_counter()
    for k in range(steps):
        fmu.setFloat64(vr_in, values[k])
        fmu.doStep(k * H, H)
        fmu.getFloat64(vr_out, nValues=12)
    elapsed = (time.perf_counter() - start) / steps * 1e6
    fmu.terminate()
    fmu.freeInstance()
    return elapsed


def controller_fmpy_time(unzipped: Path, steps: int) -> float:
    """One controller-FMU sample through fmpy: set r, y; get u; doStep (us)."""
    md = fmpy.read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid, unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctl",
    )  # fmt: skip
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr_in = [vr[f"{b}[{j + 1}]"] for b in ("r", "y") for j in range(4)]
    vr_u = [vr[f"u[{j + 1}]"] for j in range(4)]
    y = [list(Q_REF + 0.1 * np.sin(k / 50.0)) for k in range(steps)]
    start = time.perf_counter()
    for k in range(steps):
        fmu.setReal(vr_in, [*Q_REF, *y[k]])
        fmu.getReal(vr_u)
        fmu.doStep(k * H, H)
    elapsed = (time.perf_counter() - start) / steps * 1e6
    fmu.terminate()
    fmu.freeInstance()
    return elapsed


def controller_block_time(name: str, steps: int) -> float:
    """One sample of the Python controller block (compiled law) with ``step_control`` (us)."""
    block = make_controller(name, seed=100)
    y = [Q_REF + 0.1 * np.sin(k / 50.0) for k in range(steps)]
    start = time.perf_counter()
    for k in range(steps):
        block.step_control(Q_REF, y[k])
    return (time.perf_counter() - start) / steps * 1e6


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
        f"{'C host':>9}{'FMI 3 fmpy':>12}{'FMI 3 C host':>14}{'ArmPlant compiled':>19}"
        f"{'ArmPlant CasADi VM':>20}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = Path(fmpy.extract(str(fmu_path), str(Path(tmp, "fmu"))))
        fmu3 = build_fmu(Path(tmp, "fmi3", "RobotArm4.fmu"), fmi_version=3)
        unzipped3 = Path(fmpy.extract(str(fmu3), str(Path(tmp, "fmu3"))))
        host = build_c_host(Path(tmp))
        for name, code, substeps in CASES:
            fmpy_times(unzipped, code, substeps, 50)  # warm-up (loads the library)
            pairs = [fmpy_times(unzipped, code, substeps, args.steps) for _ in range(args.repeats)]
            full = min(p[0] for p in pairs)
            step_only = min(p[1] for p in pairs)
            c_time = c3_time = float("nan")
            if host is not None:
                c_time = best_of(3, c_host_time, host, unzipped, code, substeps, args.steps)
                c3_time = best_of(3, c_host_time, host, unzipped3, code, substeps, args.steps)
            f3 = best_of(args.repeats, fmpy3_time, unzipped3, code, substeps, args.steps)
            plant_time(name, substeps, "compiled", 10)  # warm-up (compiles on first use)
            compiled = best_of(3, plant_time, name, substeps, "compiled", args.steps)
            vm_steps = max(args.steps // 5, 50)
            vm = best_of(3, plant_time, name, substeps, "casadi", vm_steps)
            print(
                f"{name:<13}{substeps:>9}{full:>21.1f}{step_only:>13.1f}{c_time:>9.1f}"
                f"{f3:>12.1f}{c3_time:>14.1f}{compiled:>19.1f}{vm:>20.1f}"
            )
        print()
        header = (
            f"{'controller':<12}{'FMU via fmpy (set r,y; get u; doStep)':>39}"
            f"{'C host loop ctl+plant FMUs':>28}{'Python block (compiled)':>25}"
        )
        print(header)
        print("-" * len(header))
        for name in CONTROLLERS:
            path = build_fmu(
                Path(tmp, "ctl", f"{name}.fmu"), recipe=controller_recipe(name, seed=100)
            )
            folder = Path(fmpy.extract(str(path), str(Path(tmp, f"x-{name}"))))
            via_fmpy = best_of(args.repeats, controller_fmpy_time, folder, args.steps)
            loop = float("nan")
            if host is not None:
                loop = best_of(3, c_host_loop_time, host, unzipped, folder, args.steps)
            controller_block_time(name, 10)  # warm-up (compiles the law on first use)
            block = best_of(args.repeats, controller_block_time, name, args.steps)
            print(f"{name:<12}{via_fmpy:>39.1f}{loop:>28.1f}{block:>25.1f}")


if __name__ == "__main__":
    main()

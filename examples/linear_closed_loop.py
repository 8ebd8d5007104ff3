"""The closed loop of ``linear_closed_loop.toml``, built in Python.

P control of one arm joint modelled linearly with python-control: a reference step, the
error, a gain, the +-5 V command limit, the PWM drive (5 V command -> 6 V armature) and
the joint ``theta / V_a = K / (s (tau s + 1))``, discretised exactly (ZOH) by the master.

Run:  python examples/linear_closed_loop.py [--plot run.png]
"""

from __future__ import annotations

import argparse

import control

from nnpid_cosim.blocks import Drive, Gain, LinearPlant, Saturation, Step, Sum
from nnpid_cosim.diagram import Diagram

# One joint: N = 100, k = 0.01898 V s/rad, R = 0.28329 ohm, J = 0.02 kg m^2 at the joint give
# K = 1 / (N k) = 0.5269 rad/(V s) and tau = J R / (N k)^2 = 1.573 ms (rounded as in the TOML).
K = 0.5269  # rad/(V s)
TAU = 0.001573  # s


def build() -> Diagram:
    """Return the diagram of the loop (1 ms step)."""
    joint = control.tf([K], [TAU, 1.0, 0.0])

    d = Diagram(step=1e-3)
    d.add("ref", Step(time=0.1, final=0.5, unit="rad"))
    d.add("err", Sum("+-", unit="rad"))
    d.add("kp", Gain(20.0, input_unit="rad", output_unit="V"))
    d.add("sat", Saturation(-5.0, 5.0, unit="V"))
    d.add("drive", Drive("bipolar"))
    d.add("joint", LinearPlant(joint, input_unit="V", output_unit="rad"))
    d.connect("ref.y", "err.u1")
    d.connect("joint.y", "err.u2")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "sat.u")
    d.connect("sat.y", "drive.u")
    d.connect("drive.va", "joint.u")
    return d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", help="save a figure to this file")
    args = parser.parse_args()
    result = build().run(1.0)
    print(result, f"in {result.wall_time:.3f} s")
    print(f"joint angle at 1 s: {result['joint.y'][-1]:.6f} rad (reference 0.5 rad)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        result.plot(["ref.y", "joint.y", "kp.y", "drive.va"]).savefig(args.plot, dpi=120)


if __name__ == "__main__":
    main()

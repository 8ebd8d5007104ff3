"""nnpid-cosim: NNPID-AC neural PID controllers, a 4-joint DC-motor robot arm (CasADi model
and FMI 2.0 FMU) and a Simulink-like fixed-step co-simulation master.

Subpackages
-----------
plants
    The benchmark plant: DC motor, 4-DOF arm (CasADi), stiff-safe stepping, linear models.
blocks
    The block contract and the block library.
estimation
    Cubature rules and the square-root cubature Kalman filter.
controllers
    PID, gradient NNPID, hybrid CKF-NNPID and NNPID-AC.
analysis
    Step-response metrics, tables, figures, the physical-limit bound.
fmus
    The FMU generator.
diagram
    The co-simulation master: blocks wired into a diagram, checked, run, linearised.
files
    Diagrams as files: loading, saving (``Diagram.to_toml``), the block registry.
experiments
    The paper's experiments and ours: scenarios, tasks, the campaign engine (sweeps),
    equal tuning, the reproduction and its report.
"""

from ._compat import install as _install_moved_paths

__version__ = "0.1.0"
__all__ = ["__version__"]

_install_moved_paths()  # old import paths (nnpid_cosim.scenarios, ...) still work

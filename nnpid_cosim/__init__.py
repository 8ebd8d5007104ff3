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
"""

__version__ = "0.1.0"
__all__ = ["__version__"]

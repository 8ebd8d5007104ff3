"""FMU generator: CasADi code generation plus FMI 2.0 C glue, packed into RobotArm4.fmu."""

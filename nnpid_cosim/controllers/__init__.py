"""The paper's controllers: PID, gradient NNPID, hybrid CKF-NNPID and NNPID-AC."""

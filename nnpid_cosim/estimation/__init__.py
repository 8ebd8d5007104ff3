"""Cubature rules and the square-root cubature Kalman filter for weight estimation."""

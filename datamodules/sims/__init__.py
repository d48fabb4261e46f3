"""Simulators and demonstrators. They depend on numpy (and MuJoCo), never on torch."""

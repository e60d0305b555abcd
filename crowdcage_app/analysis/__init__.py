"""Crowd measurements through PedPy: density, speed, N-t, flow (no Qt)."""

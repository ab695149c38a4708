"""haptic-lab's browser lab: a thin Viser layer over :mod:`haptic_model`."""

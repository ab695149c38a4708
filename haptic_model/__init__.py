"""haptic-lab's pure computation: the PHANToM 1.0A, its surfaces, contact, control and engine."""

from .device import DeviceParams, Phantom

__all__ = ["DeviceParams", "Phantom"]

"""The exceptions of :mod:`cgpi`.

Every error the package raises is a :class:`CgpiError`:

* :class:`InputError` (also a :class:`ValueError`): an argument was refused
  (wrong shape or dtype, NaN, an out-of-range index, an observe without a
  pending decide). ``.field`` names the argument (``"z0"``, ``"features"``,
  ``"evidence"``, ``"stop"``, ``"action"``, ``"grounded"``, ...). The adapter
  is unchanged: its ``digest()`` is the same as before the call.
* :class:`ConfigError` (an :class:`InputError`): a configuration field
  breaks its rule or is unknown; ``.field`` is e.g. ``"kappa"`` or
  ``"optimizer.lr"``.
* :class:`StateError` (an :class:`InputError`): a state blob was refused.
* :class:`DeviceError`: the serial link or the device failed (cannot open,
  I/O error, protocol or dimension mismatch); :class:`DeviceTimeout` when no
  answer came after every retry.
* :class:`StepLogError`: a step log could not be written or read.
"""

from __future__ import annotations

from typing import Optional


class CgpiError(Exception):
    """Base class of every error raised by :mod:`cgpi`."""

    field: Optional[str] = None


class InputError(CgpiError, ValueError):
    """An argument was refused; ``.field`` names it. Nothing changed."""


class ConfigError(InputError):
    """An invalid configuration; ``.field`` names the offending key."""


class StateError(InputError):
    """A state blob was refused (wrong magic, version, dimensions, corrupt)."""


class DeviceError(CgpiError):
    """The serial link or the device failed."""


class DeviceTimeout(DeviceError):
    """No response from the device after every retry."""


class StepLogError(CgpiError):
    """A step log could not be written or read."""


__all__ = [
    "CgpiError",
    "InputError",
    "ConfigError",
    "StateError",
    "DeviceError",
    "DeviceTimeout",
    "StepLogError",
]

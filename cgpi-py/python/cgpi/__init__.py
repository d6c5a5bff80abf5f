"""CGPI from Python: Credit-Guided Policy Improvement for a frozen
vision-language navigation backbone, adapted at test time without reward.

* :class:`Adapter`: the core in this process. ``decide(z0, features,
  evidence, stop=None)`` scores a step with the adapted policy;
  ``observe(action, grounded=None)`` credits the executed action, proposes
  at most one update, verifies it and retains or rolls it back.
* :class:`Device`: the same methods on a CGPI device over a serial port.
* :class:`StepLogWriter` / :func:`read_step_log`: step logs that
  ``cgpi replay --check`` reproduces bit for bit, read back as arrays.
* :func:`evidence_stats`: the evidence statistics ``mu``, ``sigma`` of a
  source-domain step log (docs/METHOD.md §11.5).
* :func:`method_guide`: the path of the method guide, ``docs/METHOD.md`` of
  the repository, which the package carries as ``cgpi/METHOD.md``: every
  ``docs/METHOD.md §N`` in these docstrings is a section of it.

Errors are :mod:`cgpi.errors` exceptions naming the offending field.
"""

from pathlib import Path

from . import errors
from ._cgpi import (
    LOG_VERSION,
    NO_OP_BOUND,
    NUMERICS_VERSION,
    SATURATED_TANH,
    STATE_VERSION,
    Adapter,
    Counters,
    Device,
    Scores,
    StepLog,
    StepLogWriter,
    UpdateReport,
    __version__,
    read_step_log,
)
from .evidence import EvidenceStats, evidence_stats
from .errors import (
    CgpiError,
    ConfigError,
    DeviceError,
    DeviceTimeout,
    InputError,
    StateError,
    StepLogError,
)

__all__ = [
    "Adapter",
    "Device",
    "Scores",
    "UpdateReport",
    "Counters",
    "StepLogWriter",
    "StepLog",
    "read_step_log",
    "evidence_stats",
    "EvidenceStats",
    "method_guide",
    "errors",
    "CgpiError",
    "InputError",
    "ConfigError",
    "StateError",
    "DeviceError",
    "DeviceTimeout",
    "StepLogError",
    "NUMERICS_VERSION",
    "STATE_VERSION",
    "LOG_VERSION",
    "SATURATED_TANH",
    "NO_OP_BOUND",
    "__version__",
]


def method_guide() -> Path:
    """The method guide this package carries (``docs/METHOD.md`` of the
    repository, installed as ``cgpi/METHOD.md``): the method as implemented,
    its equations and symbols, the evidence guide for perception stacks and
    the numerics version. Open it with any Markdown viewer."""
    return Path(__file__).resolve().with_name("METHOD.md")

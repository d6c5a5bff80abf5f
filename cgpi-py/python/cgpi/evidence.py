"""Source-domain evidence statistics ``mu``, ``sigma`` from a step log.

The same definition as ``cgpi evidence-stats`` (docs/METHOD.md §11.5):

* ``samples="grounded"`` (the default): the grounded evidence of every
  executed move, one sample per movement step; STOP steps and offered but
  unexecuted candidates count nothing.
* ``samples="all"``: also every offered candidate's pre-action evidence,
  STOP's completion evidence included.

``mu`` is the mean and ``sigma`` the population standard deviation of each
view (Goal, Progress, Grounding, Risk as safety), in float64, rounded once to
float32. (The command line sums in log order, NumPy pairwise; after the
rounding to float32 the two agree except, rarely, in the last bit.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Dict, Sequence, Tuple, Union

import numpy as np

from ._cgpi import StepLog, read_step_log

VIEWS = ("Goal", "Progress", "Grounding", "Risk")


@dataclass(frozen=True)
class EvidenceStats:
    """Per-view statistics and what went into them."""

    mu: Tuple[float, float, float, float]
    sigma: Tuple[float, float, float, float]
    samples: int
    moves: int
    stops: int
    pool: str

    def config(self) -> Dict[str, Any]:
        """The ``evidence`` part of an ``Adapter`` configuration dict."""
        return {"evidence": {"mu": list(self.mu), "sigma": list(self.sigma)}}

    def toml(self) -> str:
        """The ``[evidence]`` section of a configuration file."""

        def arr(xs: Sequence[float]) -> str:
            # The shortest text that reads back as the same float32.
            return "[" + ", ".join(str(np.float32(x)) for x in xs) + "]"

        return (
            f"# {self.samples} samples ({self.pool}): {self.moves} executed moves,"
            f" {self.stops} STOP steps.\n"
            "# Views: Goal, Progress, Grounding, Risk (as safety); docs/METHOD.md §11.4.\n"
            "[evidence]\n"
            f"mu = {arr(self.mu)}\n"
            f"sigma = {arr(self.sigma)}\n"
        )


def evidence_stats(
    log: Union[StepLog, str, "os.PathLike[str]"], samples: str = "grounded"
) -> EvidenceStats:
    """``mu`` and ``sigma`` of the evidence in a source-domain step log.

    ``log`` is a :class:`StepLog` or the path of a step log. Raises
    ``ValueError`` for an unknown ``samples``, when nothing counts, or when a
    view is constant (``sigma`` must be > 0).
    """
    if samples not in ("grounded", "all"):
        raise ValueError(f"samples={samples!r}: expected 'grounded' or 'all'")
    lg = log if isinstance(log, StepLog) else read_step_log(log)
    action = np.asarray(lg.action)
    stop = np.asarray(lg.stop)
    moved = action != stop
    pool = [np.asarray(lg.grounded, dtype=np.float64)[moved]]
    if samples == "all":
        ev = np.asarray(lg.evidence, dtype=np.float64)
        n = np.asarray(lg.n_candidates)
        offered = np.arange(ev.shape[1])[None, :] < n[:, None]
        pool.append(ev[offered])
    x = np.concatenate(pool, axis=0).reshape(-1, 4)
    if x.shape[0] == 0:
        raise ValueError(f"no evidence to count in {len(lg)} steps ({samples})")
    mu = x.mean(axis=0)
    sigma = np.sqrt(((x - mu) ** 2).mean(axis=0))
    mu32 = mu.astype(np.float32)
    sigma32 = sigma.astype(np.float32)
    for k, s in enumerate(sigma32):
        if not s > 0:
            raise ValueError(
                f"view {k} ({VIEWS[k]}) is constant over {x.shape[0]} samples:"
                " sigma must be > 0 (docs/METHOD.md §11.4)"
            )
    m0, m1, m2, m3 = (float(v) for v in mu32)
    s0, s1, s2, s3 = (float(v) for v in sigma32)
    return EvidenceStats(
        mu=(m0, m1, m2, m3),
        sigma=(s0, s1, s2, s3),
        samples=int(x.shape[0]),
        moves=int(moved.sum()),
        stops=int(len(lg) - moved.sum()),
        pool=samples,
    )

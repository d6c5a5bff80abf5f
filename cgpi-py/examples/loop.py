"""A minimal navigation loop with CGPI between a backbone and the robot.

The backbone here is a stand-in written in NumPy (a fixed random linear
scorer over candidate embeddings); in a real stack it is DUET, BEVBert,
ETPNav or HAMT in PyTorch (see the README's "Use it from Python"). The
world is a toy: each candidate has a hidden quality, and the grounded
evidence after a move is that quality seen through noise.

    python examples/loop.py [--profile firmware|reference] [--steps 300] [--log run.cgpilog]

Then `cgpi replay run.cgpilog --check` reproduces the run bit for bit.
"""

from __future__ import annotations

import argparse

import numpy as np

import cgpi


class StandInBackbone:
    """Scores candidates from their embeddings; exposes the features CGPI reranks."""

    def __init__(self, dim: int, features: int, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.w = rng.normal(0, 1 / np.sqrt(dim), dim)
        self.proj = rng.normal(0, 1 / np.sqrt(dim), (dim, features))

    def __call__(self, emb: np.ndarray):
        logits = emb @ self.w  # z0, shape (n,)
        feats = np.tanh(emb @ self.proj)  # f_j, shape (n, F)
        return logits, feats


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="firmware", choices=["firmware", "reference"])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--log", default=None, help="record a step log here")
    args = ap.parse_args()

    adapter = cgpi.Adapter(args.profile, {"warmup": 4})
    n_max, n_feat = adapter.dims[0], adapter.dims[1]
    dim = 32
    backbone = StandInBackbone(dim, n_feat)
    rng = np.random.default_rng(1)
    log = cgpi.StepLogWriter(args.log, adapter) if args.log else None

    chose_best = 0
    step_in_episode = 0
    adapter.begin_episode()
    for t in range(args.steps):
        n = int(rng.integers(3, n_max + 1))  # n - 1 moves and STOP
        emb = rng.normal(0, 1, (n, dim))
        quality = rng.normal(0, 1, n)  # hidden from everything but the world
        z0, feats = backbone(emb)
        # Pre-action hypotheses (Goal, Progress, Grounding, Risk) per candidate:
        # noisy views of the quality; the last row is STOP's completion evidence.
        hyp = quality[:, None] + rng.normal(0, 1.0, (n, 4))
        stop = n - 1
        scores = adapter.decide(z0, feats, hyp, stop=stop)

        if step_in_episode == 7:  # end the episode with STOP
            report = adapter.observe(stop)
            adapter.begin_episode()
            step_in_episode = 0
        else:
            moves = scores.probs[:stop]
            action = int(np.argmax(moves))
            chose_best += int(action == int(np.argmax(quality[:stop])))
            grounded = quality[action] + rng.normal(0, 0.3, 4)  # the next observation
            report = adapter.observe(action, grounded)
            step_in_episode += 1
        if t % 50 == 0:
            print(f"step {t:4d}: {report.outcome:<11} {report.reason or '':<13} "
                  f"credit {report.credit:+.3f}  |V| = {report.memory_len}")

    if log is not None:
        log.close()
    c = adapter.counters
    print(f"{c.decisions} decisions, {c.proposals} proposals, {c.retained} retained, "
          f"rolled back {c.rolled_back}")
    print(f"digest {adapter.digest():016x}")


if __name__ == "__main__":
    main()

"""`cgpi.evidence_stats` (docs/METHOD.md §11.5): by hand from the stream a
log recorded, and the same numbers as `cgpi evidence-stats` (the Rust CLI)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

import cgpi
from conftest import make_stream, run_stream


def cli_stats(cgpi_bin, path, samples):
    out = subprocess.run(
        [str(cgpi_bin), "evidence-stats", "--samples", samples, str(path)],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    values = {}
    for line in out.stdout.splitlines():
        if line.startswith(("mu = ", "sigma = ")):
            key, arr = line.split(" = ")
            values[key] = [float(x) for x in arr.strip("[]").split(", ")]
    return values["mu"], values["sigma"]


@pytest.mark.parametrize("samples", ["grounded", "all"])
def test_evidence_stats_by_hand_and_against_the_cli(tmp_path, cgpi_bin, samples):
    stream = make_stream("firmware", 60, seed=5)
    a = cgpi.Adapter("firmware")
    path = tmp_path / "source.cgpilog"
    with cgpi.StepLogWriter(path, a):
        run_stream(a, stream)

    # By hand, from what the stream fed in.
    pool = [s.grounded for s in stream if s.grounded is not None]
    if samples == "all":
        pool += [e for s in stream for e in s.evidence]
    x = np.array(pool, dtype=np.float64)
    mu = x.mean(axis=0).astype(np.float32)
    sigma = x.std(axis=0).astype(np.float32)  # population: ddof = 0

    st = cgpi.evidence_stats(path, samples=samples)
    assert st.samples == len(pool)
    assert st.moves == sum(s.grounded is not None for s in stream)
    assert st.stops == len(stream) - st.moves
    np.testing.assert_allclose(st.mu, mu, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(st.sigma, sigma, rtol=1e-6)
    assert st == cgpi.evidence_stats(cgpi.read_step_log(path), samples=samples)

    cli_mu, cli_sigma = cli_stats(cgpi_bin, path, samples)
    np.testing.assert_allclose(st.mu, cli_mu, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(st.sigma, cli_sigma, rtol=1e-6)

    # The statistics configure an adapter as they are.
    b = cgpi.Adapter("firmware", st.config())
    assert b.config["evidence"]["mu"] == pytest.approx(list(st.mu))
    assert "[evidence]\nmu = [" in st.toml()


def test_evidence_stats_refusals(tmp_path):
    stream = [s for s in make_stream("firmware", 12, seed=3) if s.grounded is None]
    a = cgpi.Adapter("firmware")
    path = tmp_path / "stops.cgpilog"
    with cgpi.StepLogWriter(path, a):
        run_stream(a, stream)
    with pytest.raises(ValueError, match="no evidence"):
        cgpi.evidence_stats(path)
    with pytest.raises(ValueError, match="expected 'grounded' or 'all'"):
        cgpi.evidence_stats(path, samples="some")

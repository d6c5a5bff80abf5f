"""`cgpi.Device` with its default options over a faulty line (issue 16): the
project's relay (`cgpi-relay`, tests/src/relay.rs) sits on a real pty between
the device and the firmware under QEMU and flips, drops, inserts and
duplicates bytes in both directions at 3e-3 per byte; the board is also
rebooted three times. Every score and report, and the final state, must be
bit for bit those of the in-process core on the same stream, and the link's
counters (`stats()["link"]`) must show the damage it rode out."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

import cgpi
from conftest import ROOT, Qemu, make_stream, require_firmware, run_stream

RESETS = {40: "before decide", 97: "between decide and observe", 171: "before decide"}


def relay_bin() -> Path:
    env = os.environ.get("CGPI_RELAY_BIN")
    if env:
        return Path(env)
    for sub in ("debug", "release"):
        p = ROOT / "target" / sub / "cgpi-relay"
        if p.exists():
            return p
    pytest.fail("the relay is not built: cargo build -p cgpi-tests --bin cgpi-relay")


@pytest.fixture
def faulty():
    elf = require_firmware()
    d = tempfile.mkdtemp(prefix="cgpi-mon")
    q = Qemu(elf, monitor=str(Path(d) / "mon"))
    relay = subprocess.Popen(
        [str(relay_bin()), q.pty, "3e-3", "1607"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert relay.stdout is not None
    line = relay.stdout.readline()
    assert line.startswith("relay: "), line
    yield q, line.split(" ", 1)[1].strip()
    assert relay.stdin is not None
    relay.stdin.close()
    relay.wait(timeout=10)
    q.close()
    shutil.rmtree(d, ignore_errors=True)


def test_device_holds_on_a_faulty_line_bit_for_bit(faulty):
    q, pty = faulty
    stream = make_stream("firmware", 200, seed=61)
    a = cgpi.Adapter("firmware", {"warmup": 2})
    want_scores, want_reports = run_stream(a, stream)

    dev = cgpi.Device(pty)  # the default timeout and deadline
    dev.configure({"warmup": 2})
    got_scores, got_reports = [], []
    with pytest.warns(RuntimeWarning, match="rebooted"):
        for t, s in enumerate(stream):
            if s.begin:
                dev.begin_episode()
            if RESETS.get(t) == "before decide":
                q.system_reset()
            got_scores.append(dev.decide(s.z0, s.features, s.evidence, stop=s.stop))
            if RESETS.get(t) == "between decide and observe":
                q.system_reset()
            got_reports.append(dev.observe(s.action, s.grounded))
    assert dev.recoveries == len(RESETS)
    for gs, ws, gr, wr in zip(got_scores, want_scores, got_reports, want_reports):
        assert np.array_equal(gs.logits.view(np.uint32), ws.logits.view(np.uint32))
        assert np.array_equal(gs.probs.view(np.uint32), ws.probs.view(np.uint32))
        assert gr.as_dict() == wr.as_dict() or np.isnan(wr.credit)
    assert dev.digest() == a.digest()
    link = dev.stats()["link"]
    assert link["damaged"] + link["unverified"] > 0, link
    assert link["attempts"] > link["requests"], link
    dev.close()

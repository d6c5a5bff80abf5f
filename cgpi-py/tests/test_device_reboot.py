"""`cgpi.Device` brings a rebooted device back: the firmware under QEMU is
rebooted through QEMU's monitor (`system_reset`) at three points of a
150-step run (right after `begin_episode`, between a `decide` and its
`observe`, and after the checkpoint at step 100); every score, every update
report and the final state must still be bit for bit those of the
in-process core on the same stream, which never rebooted."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import cgpi
from conftest import Qemu, make_stream, require_firmware, run_stream

# step -> when the board is rebooted during that step
RESETS = {60: "after begin_episode", 88: "between decide and observe", 131: "before decide"}


@pytest.fixture
def rebootable():
    elf = require_firmware()
    d = tempfile.mkdtemp(prefix="cgpi-mon")  # short: a socket path has ~100 bytes
    q = Qemu(elf, monitor=str(Path(d) / "mon"))
    yield q
    q.close()
    shutil.rmtree(d, ignore_errors=True)


def test_device_recovers_from_reboots_bit_for_bit(rebootable):
    stream = make_stream("firmware", 150, seed=53)
    a = cgpi.Adapter("firmware", {"warmup": 2})
    want_scores, want_reports = run_stream(a, stream)

    dev = cgpi.Device(rebootable.pty, timeout=3.0, deadline=30.0)  # checkpoint_every=100
    dev.configure({"warmup": 2})
    assert dev.recoveries == 0
    got_scores, got_reports = [], []
    with pytest.warns(RuntimeWarning, match="rebooted") as warned:
        for t, s in enumerate(stream):
            if s.begin:
                dev.begin_episode()
            if RESETS.get(t) in ("after begin_episode", "before decide"):
                rebootable.system_reset()
            got_scores.append(dev.decide(s.z0, s.features, s.evidence, stop=s.stop))
            if RESETS.get(t) == "between decide and observe":
                rebootable.system_reset()
            got_reports.append(dev.observe(s.action, s.grounded))
    assert len(warned) == len(RESETS)
    assert dev.recoveries == len(RESETS)
    for gs, ws, gr, wr in zip(got_scores, want_scores, got_reports, want_reports):
        assert np.array_equal(gs.logits.view(np.uint32), ws.logits.view(np.uint32))
        assert np.array_equal(gs.probs.view(np.uint32), ws.probs.view(np.uint32))
        assert gr.as_dict() == wr.as_dict() or np.isnan(wr.credit)
    assert dev.counters.decisions == 150
    assert dev.digest() == a.digest()
    assert dev.state() == a.state()
    # The device did reboot: its frame count started again after step 131
    # (a run without a reboot answers at least 150 decide + 150 observe +
    # 25 begin_episode frames).
    assert dev.stats()["frames_ok"] < 325
    dev.close()


def test_device_recovers_to_an_uploaded_state(rebootable):
    # A state uploaded mid-decision (the pending decision inside the blob)
    # becomes the checkpoint; a reboot before the observe and one after it
    # both come back to where the in-process core is.
    stream = make_stream("firmware", 20, seed=59)
    a = cgpi.Adapter("firmware")
    run_stream(a, stream[:12])
    s = stream[12]
    a.decide(s.z0, s.features, s.evidence, stop=s.stop)
    dev = cgpi.Device(rebootable.pty, timeout=3.0, deadline=30.0, checkpoint_every=5)
    dev.load_state(a.state())
    rebootable.system_reset()
    with pytest.warns(RuntimeWarning, match="rebooted"):
        got = dev.observe(s.action, s.grounded)
    want = a.observe(s.action, s.grounded)
    assert got.as_dict() == want.as_dict() or np.isnan(want.credit)
    rest = stream[13:]
    want_scores, _ = run_stream(a, rest)
    rebootable.system_reset()
    with pytest.warns(RuntimeWarning, match="rebooted"):
        got_scores, _ = run_stream(dev, rest)
    for gs, ws in zip(got_scores, want_scores):
        assert np.array_equal(gs.probs.view(np.uint32), ws.probs.view(np.uint32))
    assert dev.recoveries == 2
    assert dev.digest() == a.digest()
    dev.close()

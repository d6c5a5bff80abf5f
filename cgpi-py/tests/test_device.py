"""`cgpi.Device` against the firmware under QEMU (mps2-an386, UART on a
pty): the same bits as the in-process core, a device-recorded log that the
in-process replay reproduces, bad input refused with the device unchanged,
and link errors as DeviceError."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

import cgpi
from conftest import make_stream, run_stream


@pytest.fixture(scope="module")
def device(qemu):
    d = cgpi.Device(qemu.pty, timeout=3.0, deadline=30.0)
    yield d
    d.close()


def test_info_and_stats(device):
    info = device.info()
    assert info["dims"] == [8, 8, 8, 4, 32]
    assert device.profile == "firmware" and device.dims == [8, 8, 8, 4, 32]
    assert info["state_digest"] == device.digest()
    st = device.stats()
    assert st["frames_ok"] > 0 and "errors" in st


def test_device_matches_the_core_bit_for_bit(device, tmp_path, cgpi_bin):
    device.configure({"warmup": 2})
    a = cgpi.Adapter("firmware", {"warmup": 2})
    assert device.digest() == a.digest()
    stream = make_stream("firmware", 40, seed=31)
    path = tmp_path / "device.cgpilog"
    with cgpi.StepLogWriter(path, device):
        dev_scores, dev_reports = run_stream(device, stream)
    scores, reports = run_stream(a, stream)
    for ds, s, dr, r in zip(dev_scores, scores, dev_reports, reports):
        assert np.array_equal(ds.logits.view(np.uint32), s.logits.view(np.uint32))
        assert np.array_equal(ds.probs.view(np.uint32), s.probs.view(np.uint32))
        assert dr.as_dict() == r.as_dict() or np.isnan(r.credit)
    assert device.digest() == a.digest()
    assert device.state() == a.state()
    c = device.counters
    assert c.decisions == 40 and c.retained == a.counters.retained
    assert device.config == a.config
    # The log the device produced replays bit for bit on the host's core.
    out = subprocess.run([str(cgpi_bin), "replay", str(path), "--check"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "identical: 40 steps" in out.stdout


def test_device_refuses_bad_input_unchanged(device):
    device.begin_episode()
    device.decide([0.0, 1.0, 0.5], np.zeros((3, 8)), np.zeros((3, 4)), stop=2)
    before = device.digest()
    with pytest.raises(cgpi.InputError) as info:
        device.decide([0.0, np.nan, 0.5], np.zeros((3, 8)), np.zeros((3, 4)))
    assert info.value.field == "z0"  # refused by the device itself
    with pytest.raises(cgpi.InputError) as info:
        device.decide([0.0, 1.0], np.zeros((2, 7)), np.zeros((2, 4)))
    assert info.value.field == "features"
    with pytest.raises(cgpi.InputError) as info:
        device.observe(7, [0, 0, 0, 0])
    assert info.value.field == "action"
    with pytest.raises(cgpi.InputError) as info:
        device.observe(0, [0, 0, np.inf, 0])
    assert info.value.field == "grounded"
    with pytest.raises(cgpi.ConfigError) as info:
        device.configure({"kappa": 0.0})
    assert info.value.field == "kappa"
    with pytest.raises(cgpi.StateError):
        device.load_state(b"CGPI garbage")
    assert device.digest() == before
    device.observe(2)
    with pytest.raises(cgpi.InputError, match="without a pending decide"):
        device.observe(2)


def test_state_moves_between_device_and_adapter(device):
    a = cgpi.Adapter()
    run_stream(a, make_stream("firmware", 15, seed=41))
    device.load_state(a.state())
    assert device.digest() == a.digest()
    more = make_stream("firmware", 10, seed=42)
    run_stream(a, more)
    run_stream(device, more)
    assert device.digest() == a.digest()
    device.reset()
    assert device.counters.decisions == 0


def test_link_errors():
    with pytest.raises(cgpi.DeviceError, match="cannot open"):
        cgpi.Device("/dev/does-not-exist")
    # A pty nobody answers on: every retry times out.
    master, slave = os.openpty()
    try:
        with pytest.raises(cgpi.DeviceTimeout):
            cgpi.Device(os.ttyname(slave), timeout=0.2, deadline=0.5)
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(cgpi.InputError) as info:
        cgpi.Device("/dev/null", timeout=-1)
    assert info.value.field == "timeout"


def test_closed_device_raises(device):
    # Last in this file: it closes the module's device.
    with device:
        device.digest()
    with pytest.raises(cgpi.DeviceError, match="closed"):
        device.digest()

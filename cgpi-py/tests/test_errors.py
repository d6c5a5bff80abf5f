"""Every class of bad input raises the right exception naming the field and
leaves the adapter bit-identical (same digest); a refused observe keeps the
decision pending, so a corrected one can follow."""

from __future__ import annotations

import numpy as np
import pytest

import cgpi
from conftest import make_stream, run_stream

N, F = 8, 8
z = np.zeros(3, np.float32)
f = np.zeros((3, F), np.float32)
e = np.zeros((3, 4), np.float32)


def nan_at(x, idx):
    y = x.copy()
    y[idx] = np.nan
    return y


DECIDE = [
    ("z0 2-D", dict(z0=np.zeros((3, 1))), "z0"),
    ("z0 empty", dict(z0=np.zeros(0), features=np.zeros((0, F)), evidence=np.zeros((0, 4))), "z0"),
    ("too many", dict(z0=np.zeros(9), features=np.zeros((9, F)), evidence=np.zeros((9, 4))), "z0"),
    ("features F", dict(features=np.zeros((3, F - 1))), "features"),
    ("features n", dict(features=np.zeros((2, F))), "features"),
    ("features 1-D", dict(features=np.zeros(3 * F)), "features"),
    ("evidence K", dict(evidence=np.zeros((3, 3))), "evidence"),
    ("z0 NaN", dict(z0=nan_at(z, 1)), "z0"),
    ("z0 overflow", dict(z0=np.array([0.0, 1e300, 0.0])), "z0"),
    ("features inf", dict(features=np.where(np.eye(3, F) > 0, np.inf, 0.0)), "features"),
    ("evidence NaN", dict(evidence=nan_at(e, (2, 3))), "evidence"),
    ("z0 int dtype", dict(z0=np.zeros(3, np.int64)), "z0"),
    ("z0 complex", dict(z0=np.zeros(3, np.complex64)), "z0"),
    ("z0 strings", dict(z0=["a", "b", "c"]), "z0"),
    ("features object", dict(features=object()), "features"),
    ("stop out of range", dict(stop=3), "stop"),
    ("stop negative", dict(stop=-1), "stop"),
    ("stop not an int", dict(stop="1"), "stop"),
    ("stop float", dict(stop=1.0), "stop"),
    ("stop bool", dict(stop=True), "stop"),
]

OBSERVE = [
    ("action out of range", (3, [0, 0, 0, 0]), "action"),
    ("action negative", (-1, [0, 0, 0, 0]), "action"),
    ("action huge", (300, [0, 0, 0, 0]), "action"),
    ("action float", (1.5, [0, 0, 0, 0]), "action"),
    ("action None", (None, [0, 0, 0, 0]), "action"),
    ("grounded missing", (0, None), "grounded"),
    ("grounded after STOP", (2, [0, 0, 0, 0]), "grounded"),
    ("grounded NaN", (0, [0, np.nan, 0, 0]), "grounded"),
    ("grounded inf", (0, np.array([0, 0, 0, -np.inf], np.float32)), "grounded"),
    ("grounded shape", (0, [0, 0, 0]), "grounded"),
    ("grounded 2-D", (0, np.zeros((1, 4))), "grounded"),
    ("grounded int dtype", (0, np.zeros(4, np.int32)), "grounded"),
]


@pytest.fixture
def pending():
    """An adapter with history and a pending decision (STOP at index 2)."""
    a = cgpi.Adapter()
    run_stream(a, make_stream("firmware", 20, seed=4))
    a.decide(z, f, e, stop=2)
    return a


@pytest.mark.parametrize("name,override,field", DECIDE, ids=[c[0] for c in DECIDE])
def test_bad_decide(pending, name, override, field):
    before = pending.digest()
    args = dict(z0=z, features=f, evidence=e, stop=2)
    args.update(override)
    with pytest.raises(cgpi.InputError) as info:
        pending.decide(**args)
    assert isinstance(info.value, ValueError) and isinstance(info.value, cgpi.CgpiError)
    assert info.value.field == field
    assert str(info.value).startswith(field), str(info.value)
    assert pending.digest() == before
    # The earlier decision is still the pending one.
    assert pending.observe(0, [0.1, 0.2, 0.3, 0.4]).credit_kind == "movement"


@pytest.mark.parametrize("name,call,field", OBSERVE, ids=[c[0] for c in OBSERVE])
def test_bad_observe(pending, name, call, field):
    before = pending.digest()
    with pytest.raises(cgpi.InputError) as info:
        pending.observe(*call)
    assert info.value.field == field
    assert field in str(info.value)
    assert pending.digest() == before
    r = pending.observe(0, [0.1, 0.2, 0.3, 0.4])
    assert r.memory_len >= 1


def test_observe_without_decide():
    a = cgpi.Adapter()
    before = a.digest()
    with pytest.raises(cgpi.InputError, match="without a pending decide") as info:
        a.observe(0, [0, 0, 0, 0])
    assert info.value.field is None
    assert a.digest() == before


def test_reference_profile_shapes():
    a = cgpi.Adapter("reference")
    before = a.digest()
    with pytest.raises(cgpi.InputError, match=r"features: expected shape \(3, 16\)"):
        a.decide(z, f, e)
    with pytest.raises(cgpi.InputError, match="at most 16"):
        a.decide(np.zeros(17), np.zeros((17, 16)), np.zeros((17, 4)))
    assert a.digest() == before


CONFIG = [
    ({"kappa": 2.0}, "kappa"),
    ({"alpha": float("nan")}, "alpha"),
    ({"optimizer": {"beta1": 1.0}}, "optimizer.beta1"),
    ({"optimizer": {"kind": "sgd", "lr": -1.0}}, "optimizer.lr"),
    ({"warmup": 40}, "warmup"),
    ({"warmup": -1}, "warmup"),
    ({"evidence": {"sigma": [1, 0, 1, 1]}}, "evidence.sigma[1]"),
    ({"alpha": "big"}, "alpha"),
    ({"signal": "cgpj"}, "signal"),
    ({"delta_k": 1.0}, "delta_k"),
    ({"ablation": {"verification": 1.5}}, "ablation.verification"),
]


@pytest.mark.parametrize("cfg,field", CONFIG, ids=[c[1] for c in CONFIG])
def test_bad_config(cfg, field):
    with pytest.raises(cgpi.ConfigError) as info:
        cgpi.Adapter("firmware", cfg)
    assert isinstance(info.value, cgpi.InputError) and isinstance(info.value, ValueError)
    assert field in str(info.value), str(info.value)
    a = cgpi.Adapter()
    run_stream(a, make_stream("firmware", 6, seed=1))
    before = a.digest()
    with pytest.raises(cgpi.ConfigError):
        a.configure(cfg)
    assert a.digest() == before


def test_bad_config_sources(tmp_path):
    with pytest.raises(cgpi.ConfigError, match="nope.toml"):
        cgpi.Adapter("firmware", tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("kappa = 0.0\n")
    with pytest.raises(cgpi.ConfigError, match="kappa") as info:
        cgpi.Adapter("firmware", p)
    assert info.value.field == "kappa"
    with pytest.raises(cgpi.ConfigError):
        cgpi.Adapter("firmware", 3)
    with pytest.raises(cgpi.InputError) as info:
        cgpi.Adapter("tiny")
    assert info.value.field == "profile"


def test_bad_state():
    a = cgpi.Adapter()
    run_stream(a, make_stream("firmware", 10, seed=8))
    good = a.state()
    before = a.digest()
    ref_blob = cgpi.Adapter("reference").state()
    bad = [b"", b"CGPI", b"\x00" * 64, good[:-3], good + b"\x00", b"X" + good[1:], ref_blob]
    for blob in bad:
        with pytest.raises(cgpi.StateError) as info:
            a.load_state(blob)
        assert info.value.field == "state"
        assert a.digest() == before
    with pytest.raises(cgpi.StateError, match="capacities"):
        a.load_state(ref_blob)
    with pytest.raises(TypeError):
        a.load_state("not bytes")
    assert a.digest() == before

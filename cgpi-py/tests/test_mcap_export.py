"""`cgpi export LOG --mcap OUT.mcap`, read with the independent MCAP reader
(PyPI `mcap`) and compared value by value with `cgpi export`'s JSON lines
for the same log; every message is validated against its channel's JSON
Schema (PyPI `jsonschema`). The channels, times and counts expected here
are those documented in cgpi-cli/src/mcap_export.rs and the README."""

from __future__ import annotations

import json
import subprocess

import jsonschema
from mcap.reader import make_reader

STEP_NS = 100_000_000
OBSERVE_NS = 50_000_000
SKIPS = ["disabled", "weak_credit", "drifted"]
ROLLBACKS = ["non_finite", "warmup", "verification", "candidate_kl"]


def run(cgpi_bin, *args):
    out = subprocess.run([str(cgpi_bin), *args], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out


def no_nulls(v):
    if isinstance(v, dict):
        return {k: no_nulls(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [no_nulls(x) for x in v]
    return v


def part(src, step, episode, keys):
    body = {"step": step, "episode": episode}
    for k in keys:
        if src.get(k) is not None:
            body[k] = no_nulls(src[k])
    return body


def expected(header, steps):
    """(topic, log time, sequence, body) of every message, in file order."""
    out = []
    episodes = 0
    c = dict(decisions=0, observations=0, proposals=0, retained=0, inserted=0,
             saturated_steps=0, no_op_retains=0)
    skipped = {k: 0 for k in SKIPS}
    rolled = {k: 0 for k in ROLLBACKS}
    for i, s in enumerate(steps):
        assert s["step"] == i
        t = i * STEP_NS
        if s["begin_episode"]:
            episodes += 1
            out.append(("/cgpi/episode", t, i, {"step": i, "episode": episodes}))
        out.append(("/cgpi/decision", t, i,
                    part(s, i, episodes, ["begin_episode", "candidates", "scores"])))
        out.append(("/cgpi/update", t + OBSERVE_NS, i,
                    part(s, i, episodes, ["action", "grounded", "report"])))
        if s.get("oracle") is not None:
            out.append(("/cgpi/oracle", t + OBSERVE_NS, i,
                        part(s["oracle"], i, episodes, ["progress", "distance_to_goal"])))
        c["decisions"] += 1
        r = s.get("report")
        if r is not None:
            c["observations"] += 1
            if r["outcome"] == "retained":
                c["proposals"] += 1
                c["retained"] += 1
            elif r["outcome"] == "rolled_back":
                c["proposals"] += 1
                rolled[r["reason"]] += 1
            else:
                assert r["outcome"] == "skipped"
                skipped[r["reason"]] += 1
            c["inserted"] += bool(r["inserted"])
            # Health: every candidate saturated; a retain that moved nothing.
            c["saturated_steps"] += r["saturated"] == len(s["candidates"])
            c["no_op_retains"] += bool(r["no_op"])
        out.append(("/cgpi/counters", t + OBSERVE_NS, i, {
            "step": i, "episode": episodes, "episodes_begun": episodes, **c,
            "skipped": dict(skipped), "rolled_back": dict(rolled),
        }))
    if header.get("episode_begun_after_last_step"):
        n = len(steps)
        out.append(("/cgpi/episode", n * STEP_NS, n, {"step": n, "episode": episodes + 1}))
    return out


def assert_foxglove_reads(schema, path="message"):
    """What Foxglove's JSON Schema reader takes: an object with properties,
    each of one `type` among boolean, string, number, integer, object
    (recursively) and array (of one of those), no `oneOf` of non-constants."""
    assert schema["type"] == "object", path
    for name, prop in schema["properties"].items():
        where = f"{path}.{name}"
        assert "oneOf" not in prop, where
        assert isinstance(prop.get("type"), str), where
        if prop["type"] == "object":
            assert_foxglove_reads(prop, where)
        elif prop["type"] == "array":
            item = prop["items"]
            assert item.get("type") in ("boolean", "string", "number", "integer", "object"), where
            if item["type"] == "object":
                assert_foxglove_reads(item, where + "[]")
        else:
            assert prop["type"] in ("boolean", "string", "number", "integer"), where


def test_mcap_matches_the_json_export(tmp_path, cgpi_bin):
    demo = tmp_path / "demo"
    run(cgpi_bin, "demo", "--episodes", "4", "--out", str(demo))
    log = demo / "cgpi.steplog"
    jsonl = tmp_path / "log.jsonl"
    mcap_path = tmp_path / "log.mcap"
    run(cgpi_bin, "export", str(log), "-o", str(jsonl))
    run(cgpi_bin, "export", str(log), "--mcap", str(mcap_path))
    lines = [json.loads(line) for line in jsonl.read_text().splitlines()]
    header, steps = lines[0], lines[1:]

    got = []
    schemas = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            assert message.publish_time == message.log_time
            doc = json.loads(schema.data)
            schemas[channel.topic] = doc
            body = json.loads(message.data)
            jsonschema.validate(body, doc)  # every message fits its schema
            got.append((channel.topic, message.log_time, message.sequence, body))
        metadata = list(reader.iter_metadata())

    want = expected(header, steps)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g == w
    # Every value compared: floats are the JSON export's exact decimals.
    assert sorted(schemas) == ["/cgpi/counters", "/cgpi/decision", "/cgpi/episode",
                               "/cgpi/oracle", "/cgpi/update"]
    for doc in schemas.values():
        jsonschema.Draft202012Validator.check_schema(doc)
        assert_foxglove_reads(doc)
    assert summary.statistics.message_count == len(want)
    assert len(metadata) == 1 and metadata[0].name == "cgpi-step-log"
    assert {k: json.loads(v) for k, v in metadata[0].metadata.items()} == header
    # The demo's 4 episodes, and its oracle fields.
    assert sum(1 for m in got if m[0] == "/cgpi/episode") == 4
    with_oracle = sum(1 for s in steps if s.get("oracle") is not None)
    assert with_oracle > 0
    assert sum(1 for m in got if m[0] == "/cgpi/oracle") == with_oracle

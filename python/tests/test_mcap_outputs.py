"""MCAP files as tools nobody here wrote read them (docs/outputs.md, "MCAP with Foxglove schemas").

A short trial is written by the Rust side (the example `write_sample_mcap` of `uibo-io`),
read back by the official `mcap` Python reader with CRC validation, and every `foxglove.*`
message is validated against Foxglove's published JSON schemas from the npm package
`@foxglove/schemas` (installed once under `target/foxglove-schemas/`).

Environment: `UIBO_SAMPLE_MCAP=FILE` tests an existing file instead of writing one;
`UIBO_FOXGLOVE_SCHEMAS=DIR` points at an existing npm prefix holding `@foxglove/schemas`.

`mcap` and `jsonschema` (requirements-test.txt) are imported where they are used: without them
those tests fail with ImportError. A missing cargo, npm or node fails the tests that need it.
"""

from __future__ import annotations

import base64
import json
import math
import os
import shutil
import struct
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# The channel table of docs/outputs.md: topic -> schema name (all JSON, all in frame `world`).
TOPICS = {
    "/terrain/true": "foxglove.Grid",
    "/gp/posterior": "foxglove.Grid",
    "/robot/true": "foxglove.PoseInFrame",
    "/robot/estimate": "foxglove.PoseInFrame",
    "/robot/uncertainty": "foxglove.SceneUpdate",
    "/robot/path_true": "foxglove.PosesInFrame",
    "/robot/path_estimate": "foxglove.PosesInFrame",
    "/observations": "foxglove.PointCloud",
    "/planner/target": "foxglove.SceneUpdate",
    "/metrics": "uibo.Metrics",
}
# The sample trial: the start plus 5 planner iterations.
ITERATIONS = 6
FLOAT32 = 7


@pytest.fixture(scope="session")
def sample_mcap(tmp_path_factory, request) -> Path:
    given = os.environ.get("UIBO_SAMPLE_MCAP")
    if given:
        return Path(given)
    example = request.getfixturevalue("rust_examples")  # rust_builds.py
    out = tmp_path_factory.mktemp("mcap") / "sample.mcap"
    subprocess.run(
        [str(example / "write_sample_mcap"), str(out)], cwd=REPO, check=True, timeout=600
    )
    return out


@pytest.fixture(scope="session")
def foxglove_schemas() -> dict[str, dict]:
    """Foxglove's published JSON schemas by name (`foxglove.Grid`, ...)."""
    prefix = Path(os.environ.get("UIBO_FOXGLOVE_SCHEMAS", REPO / "target" / "foxglove-schemas"))
    package = prefix / "node_modules" / "@foxglove" / "schemas"
    if not package.is_dir():
        if shutil.which("npm") is None:
            pytest.fail(
                f"npm is needed to install @foxglove/schemas under {prefix} "
                "(or set UIBO_FOXGLOVE_SCHEMAS to a prefix holding it)"
            )
        prefix.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            ["npm", "install", "--silent", "--no-audit", "--no-fund", "--prefix", str(prefix),
             "@foxglove/schemas@^2"],
            check=True,
            timeout=600,
        )
    schemas: dict[str, dict] = {}
    # Some releases ship the schema files themselves ...
    for path in sorted(package.glob("**/jsonschema/*.json")):
        schema = json.loads(path.read_text())
        if isinstance(schema, dict) and "title" in schema:
            schemas[schema["title"]] = schema
    # ... the current ones export them from `@foxglove/schemas/jsonschema`.
    if not schemas:
        if shutil.which("node") is None:
            pytest.fail(f"node is needed to read {package / 'jsonschema'}")
        dump = subprocess.run(
            ["node", "-e",
             "process.stdout.write(JSON.stringify(require(process.argv[1])))",
             str(package / "jsonschema")],
            check=True,
            capture_output=True,
            timeout=120,
        )
        for schema in json.loads(dump.stdout).values():
            if isinstance(schema, dict) and "title" in schema:
                schemas[schema["title"]] = schema
    assert "foxglove.Grid" in schemas, f"no foxglove.Grid among {sorted(schemas)[:5]}..."
    return schemas


@pytest.fixture(scope="session")
def messages(sample_mcap) -> list[tuple]:
    """(schema, channel, message, decoded JSON) for every message, read with CRC validation."""
    from mcap import reader as mcap_reader

    out = []
    with open(sample_mcap, "rb") as f:
        reader = mcap_reader.make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            out.append((schema, channel, message, json.loads(message.data)))
    return out


def validator_for(schema: dict):
    import jsonschema

    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)


def decode(data: str) -> bytes:
    return base64.b64decode(data, validate=True)


def test_the_file_reads_back_with_crc_validation_through_both_official_readers(sample_mcap):
    from mcap import reader as mcap_reader
    from mcap import stream_reader as mcap_stream_reader

    with open(sample_mcap, "rb") as f:
        reader = mcap_reader.make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        assert stats.channel_count == len(TOPICS)
        # /terrain/true once, every other channel once per iteration.
        assert stats.message_count == 1 + (len(TOPICS) - 1) * ITERATIONS
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert sum(1 for _ in reader.iter_messages()) == stats.message_count
    # The streaming reader also checks the data section CRC at the data end record.
    with open(sample_mcap, "rb") as f:
        records = list(mcap_stream_reader.StreamReader(f, validate_crcs=True).records)
    assert any(type(r).__name__ == "DataEnd" for r in records)
    assert any(type(r).__name__ == "Footer" for r in records)


def test_every_topic_of_outputs_md_is_present_with_its_schema_and_json_encoding(messages):
    seen = {}
    counts = Counter()
    for schema, channel, _, _ in messages:
        assert schema is not None, channel.topic
        assert schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        seen[channel.topic] = schema.name
        counts[channel.topic] += 1
    assert seen == TOPICS
    assert counts == {t: (1 if t == "/terrain/true" else ITERATIONS) for t in TOPICS}


def test_every_foxglove_message_validates_against_foxglove_published_schemas(
    messages, foxglove_schemas
):
    validators = {}
    checked = Counter()
    for schema, channel, _, value in messages:
        if not schema.name.startswith("foxglove."):
            continue
        assert schema.name in foxglove_schemas, f"Foxglove publishes no {schema.name}"
        if schema.name not in validators:
            validators[schema.name] = validator_for(foxglove_schemas[schema.name])
        errors = sorted(validators[schema.name].iter_errors(value), key=str)
        assert not errors, f"{channel.topic}: {errors[0].message} at {list(errors[0].path)}"
        checked[schema.name] += 1
    assert set(checked) == {s for s in TOPICS.values() if s.startswith("foxglove.")}


def test_every_message_validates_against_the_schema_text_in_the_file(messages):
    import jsonschema

    for schema, channel, _, value in messages:
        jsonschema.validate(value, json.loads(schema.data), cls=jsonschema.Draft202012Validator)


def property_tree(schema: dict) -> dict:
    """Field names of a schema, nested through objects and arrays of objects."""
    tree = {}
    for name, sub in schema.get("properties", {}).items():
        if sub.get("type") == "array":
            sub = sub.get("items", {})
        tree[name] = property_tree(sub) if "properties" in sub else None
    return tree


def test_our_schema_text_names_exactly_foxglove_fields(messages, foxglove_schemas):
    for schema, channel, _, _ in messages:
        if schema.name.startswith("foxglove."):
            ours = json.loads(schema.data)
            assert ours["title"] == schema.name
            assert property_tree(ours) == property_tree(foxglove_schemas[schema.name]), channel.topic


def test_binary_fields_are_standard_base64_and_grids_follow_the_layout(messages):
    for schema, channel, _, value in messages:
        if schema.name == "foxglove.Grid":
            data = decode(value["data"])
            fields = value["fields"]
            assert all(f["type"] == FLOAT32 for f in fields)
            assert value["cell_stride"] == 4 * len(fields)
            assert value["row_stride"] == value["column_count"] * value["cell_stride"]
            assert len(data) % value["row_stride"] == 0
            rows = len(data) // value["row_stride"]
            assert rows == value["column_count"], "the sample map is square"
            names = [f["name"] for f in fields]
            expected = ["vibration"] if channel.topic == "/terrain/true" else ["mean", "std", "acquisition"]
            assert names == expected
            floats = struct.unpack(f"<{len(data) // 4}f", data)
            assert all(math.isfinite(v) for v in floats)
            if channel.topic == "/gp/posterior":
                std = floats[1::3]
                assert min(std) >= 0.0
        if schema.name == "foxglove.PointCloud":
            data = decode(value["data"])
            assert [f["name"] for f in value["fields"]] == ["x", "y", "z", "vibration"]
            assert len(data) % value["point_stride"] == 0


def test_log_times_are_simulated_nanoseconds_matching_each_message_timestamp(messages):
    last = {}
    for schema, channel, message, value in messages:
        stamp = value.get("timestamp")
        if stamp is not None:
            assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == message.log_time
        assert message.log_time >= last.get(channel.topic, 0)
        last[channel.topic] = message.log_time
    terrain = [m for _, c, m, _ in messages if c.topic == "/terrain/true"]
    assert [m.log_time for m in terrain] == [0]
    metrics = [(m.log_time, v) for _, c, m, v in messages if c.topic == "/metrics"]
    for log_time, v in metrics:
        seconds = v["time"] if v["time"] and v["time"] > 0 else v["iteration"]
        assert abs(log_time - seconds * 1e9) <= 1.0


def test_paths_and_observations_grow_by_one_per_iteration_and_frames_are_world(messages):
    by_topic = {}
    for schema, channel, _, value in messages:
        by_topic.setdefault(channel.topic, []).append(value)
        if schema.name.startswith("foxglove."):
            frames = [value.get("frame_id")] + [e["frame_id"] for e in value.get("entities", [])]
            assert all(f == "world" for f in frames if f is not None), channel.topic
    for topic in ["/robot/path_true", "/robot/path_estimate"]:
        assert [len(v["poses"]) for v in by_topic[topic]] == list(range(1, ITERATIONS + 1))
    sizes = [len(decode(v["data"])) // v["point_stride"] for v in by_topic["/observations"]]
    assert sizes == list(range(1, ITERATIONS + 1)), "one observation on arrival per iteration"
    last_true = by_topic["/robot/true"][-1]["pose"]["position"]
    metrics = by_topic["/metrics"][-1]
    assert (last_true["x"], last_true["y"]) == pytest.approx((metrics["true_x"], metrics["true_y"]))


def test_uncertainty_is_a_flat_two_sigma_sphere_at_the_estimate(messages):
    scene = [v for _, c, _, v in messages if c.topic == "/robot/uncertainty"]
    metrics = [v for _, c, _, v in messages if c.topic == "/metrics"]
    for update, m in zip(scene, metrics, strict=True):
        (entity,) = update["entities"]
        (sphere,) = entity["spheres"]
        sigma = math.sqrt(m["estimate_variance"])
        assert sphere["size"]["x"] == pytest.approx(4 * sigma)
        assert sphere["size"]["y"] == pytest.approx(4 * sigma)
        assert sphere["size"]["z"] < sphere["size"]["x"]
        p = sphere["pose"]["position"]
        assert (p["x"], p["y"]) == pytest.approx((m["estimate_x"], m["estimate_y"]))


def test_the_planner_target_carries_a_text_label(messages):
    targets = [v for _, c, _, v in messages if c.topic == "/planner/target"]
    for k, update in enumerate(targets):
        (entity,) = update["entities"]
        (text,) = entity["texts"]
        assert text["text"].startswith("start" if k == 0 else f"target {k} ")


def test_run_metadata_and_config_attachment_describe_the_run(sample_mcap):
    from mcap import reader as mcap_reader

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # requirements-test.txt installs tomli on 3.10
        import tomli as tomllib

    with open(sample_mcap, "rb") as f:
        reader = mcap_reader.make_reader(f, validate_crcs=True)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
    assert set(metadata) == {"uibo.run"}
    run = metadata["uibo.run"]
    assert set(run) == {"version", "method", "trial", "seed"}
    assert run["method"] and run["trial"].isdigit() and run["seed"].isdigit()
    if not os.environ.get("UIBO_SAMPLE_MCAP"):
        assert (run["method"], run["trial"]) == ("uibo-ducb", "0")
    assert set(attachments) == {"config.toml"}
    config = attachments["config.toml"]
    assert config.media_type == "application/toml"
    parsed = tomllib.loads(config.data.decode())
    assert parsed["iterations"] == ITERATIONS - 1
    assert str(parsed["seed"]) == run["seed"]

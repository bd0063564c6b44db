"""Hostile documents: every bad spec or scene file is one SpecError line, fast and bounded.

Alias bombs, deep nesting, binary files, duplicate keys, booleans for numbers, absurd magnitudes,
files of the wrong kind, secrets behind ``scene.file``. Each family is a hypothesis strategy with
few examples; the file runs in seconds.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from casplan import Robot, RobotModelError, SpecError, load_spec
from casplan.cli import main
from casplan.scene import Scene
from casplan.spec.models import SceneSpec
from casplan.spec.plain_yaml import parse_yaml
from casplan.spec.reader import LIMITS, Limits, read_document

from .conftest import JOINT_TARGET, TUTORIAL_REQUEST

FEW = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
BASE = "basic_info: {n_steps: 10, manip: rightarm}\ninit_info: {type: stationary}\n"
SECRET = "root:$6$SECRETHASH:19000:0:99999:7:::"


def _error(source, seconds: float = 5.0) -> SpecError:
    """The SpecError of loading ``source``, checked to be one bounded line, quickly."""
    start = time.perf_counter()
    with pytest.raises(SpecError) as info:
        load_spec(source)
    assert time.perf_counter() - start < seconds
    message = str(info.value)
    assert "\n" not in message and len(message) < 500, message
    return info.value


BOMB_FIELDS = {"top": "laughs", "data": "init_info.data", "coeffs": "costs[0].params.coeffs"}


def _bomb(breadth: int, levels: int, field: str) -> str:
    """A billion-laughs YAML spec whose anchors live inside one field: level i lists level
    i − 1 ``breadth`` times, so the field expands to Σ breadth^k values."""
    laughs = [f"&l0 [{', '.join(['1.0'] * breadth)}]"]
    laughs += [f"&l{i} [{', '.join([f'*l{i - 1}'] * breadth)}]" for i in range(1, levels + 1)]
    value = f"[{', '.join(laughs)}]"
    return {
        "top": f"{BASE}laughs: {value}\n",
        "data": f"basic_info: {{n_steps: 10, manip: rightarm}}\n"
        f"init_info: {{type: given_traj, data: {value}}}\n",
        "coeffs": f"{BASE}costs: [{{type: joint_vel, params: {{coeffs: {value}}}}}]\n",
    }[field]


@FEW
@given(
    breadth=st.integers(2, 12),
    levels=st.integers(1, 12),
    field=st.sampled_from(["top", "data", "coeffs"]),
)
def test_alias_bombs_are_refused_by_their_expanded_size(breadth, levels, field):
    expanded = sum(breadth**k for k in range(1, levels + 2))
    err = _error(_bomb(breadth, levels, field), seconds=2.0)
    assert err.path.startswith(BOMB_FIELDS[field]) or f"key '{BOMB_FIELDS[field]}'" in err.message
    if expanded > 1.01 * LIMITS.max_nodes:  # else small enough to read: the spec is wrong
        assert "values once aliases are expanded" in err.message and "line" in err.message


def test_billion_laughs_in_a_typed_field_stops_in_milliseconds():
    err = _error(_bomb(10, 9, "data"), seconds=1.0)
    assert err.path.startswith("init_info.data[") and "2000000 values" in err.message


@pytest.mark.parametrize("pure_python", [False, True])
def test_both_yaml_parsers_bound_aliases_depth_and_keys(pure_python):
    from casplan.spec.plain_yaml import DocumentProblem

    cases = {
        "a: &a [*a]": "inside the collection it names",
        "a: " + "[" * 5000 + "]" * 5000: "nested deeper than 64",
        "a: 1\nb: 2\na: 3": "duplicate key 'a' (line 3; first at line 1)",
        _bomb(10, 7, "top"): "values once aliases are expanded",
    }
    for text, words in cases.items():
        with pytest.raises(DocumentProblem, match=re.escape(words)):
            parse_yaml(text, "<t>", LIMITS, pure_python=pure_python)
    few_aliases = Limits(max_aliases=3)
    with pytest.raises(DocumentProblem, match="more than 3 aliases"):
        parse_yaml("a: &a 1\nb: [*a, *a, *a, *a]", "<t>", few_aliases, pure_python=pure_python)


def test_merge_keys_still_work_and_may_be_overridden():
    data = read_document("base: &b {x: 1, y: 2}\nuse: {<<: *b, y: 3}\n", "doc")
    assert data["use"] == {"x": 1, "y": 3}


@FEW
@given(depth=st.integers(65, 3000), fmt=st.sampled_from(["json", "yaml"]))
def test_deep_nesting_is_one_clean_error(depth, fmt):
    inner = "[" * depth + "]" * depth
    text = f'{{"init_info": {inner}}}' if fmt == "json" else f"init_info: {inner}\n"
    assert "nested deeper than 64" in _error(text).message


def test_the_reviewers_depths_json_1000_and_yaml_10000(tmp_path):
    deep_json = tmp_path / "deep.json"
    deep_json.write_text('{"a": ' + "[" * 1000 + "]" * 1000 + "}")
    deep_yaml = tmp_path / "deep.yaml"
    deep_yaml.write_text("a: " + "[" * 10_000 + "]" * 10_000 + "\n")
    for path in (deep_json, deep_yaml):
        err = _error(path)
        assert "nested" in err.message and str(path) in str(err)


@FEW
@given(content=st.binary(min_size=1, max_size=300))
def test_binary_files_raise_only_spec_errors(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("bin") / "spec.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + content)
    err = _error(path)
    assert "not UTF-8" in err.message or "binary" in err.message


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("basic_info: {manip: é}\n".encode("latin-1"), "not UTF-8 text (invalid byte at offset"),
        ("basic_info: {}\n".encode("utf-16"), "binary"),
        (b"basic_info: \x00\n", "binary"),
    ],
)
def test_non_utf8_spec_files(tmp_path, content, words):
    path = tmp_path / "s.yaml"
    path.write_bytes(content)
    assert words in _error(path).message


def test_a_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "s.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(TUTORIAL_REQUEST).encode())
    assert load_spec(path).raw.basic_info.n_steps == 10


@pytest.mark.parametrize(
    ("text", "path", "words"),
    [
        (
            '{"basic_info": {"n_steps": 10, "n_steps": 3, "manip": "rightarm"}}',
            "basic_info",
            "duplicate key 'n_steps'",
        ),
        ('{"costs": [{"type": "a", "type": "b"}]}', "costs[0]", "duplicate key 'type'"),
        (
            "basic_info: {n_steps: 10, manip: rightarm}\ninit_info: {type: stationary}\n"
            "basic_info: {n_steps: 3}\n",
            "",
            "duplicate key 'basic_info' (line 3; first at line 1)",
        ),
        (
            "basic_info:\n  n_steps: 10\n  manip: rightarm\n  n_steps: 3\n",
            "basic_info",
            "duplicate key 'n_steps' (line 4; first at line 2)",
        ),
    ],
)
def test_duplicate_keys_name_the_key_and_where(text, path, words):
    err = _error(text)
    assert err.path == path and words in err.message


def test_files_of_the_wrong_kind_get_a_sentence(tmp_path):
    (tmp_path / "notes.txt").write_text("basic_info: {}\n")
    folder = tmp_path / "specs.yaml"
    folder.mkdir()
    assert "is a folder; give a .yaml, .yml or .json spec file" in _error(tmp_path).message
    assert "is a folder" in _error(str(folder)).message
    for source in (tmp_path / "notes.txt", str(tmp_path / "notes.txt")):
        assert "is a .txt file, not a spec file" in _error(source).message
    assert "not found" in _error(str(tmp_path / "none" / "spec")).message
    assert "neither a spec nor an existing" in _error("spec_without_suffix").message


@pytest.mark.parametrize("name", ["shadow", "secrets.yaml", "secrets.json", "id_rsa.yml"])
def test_a_scene_file_that_is_not_one_is_never_quoted(tmp_path, name):
    secret = tmp_path / name
    secret.write_text(f"{SECRET}\nformat: {SECRET}\napi_key: {SECRET}\n")
    with pytest.raises(SpecError) as info:
        Scene.from_spec(SceneSpec(file=str(secret)), tmp_path)
    message = str(info.value)
    assert "SECRET" not in message and "api_key" not in message
    assert info.value.path == "scene.file" and "scene file" in message


def test_a_mapping_scene_file_with_another_format_is_not_quoted(tmp_path):
    other = tmp_path / "config.yaml"
    other.write_text(f"format: '{SECRET}'\napi_key: x\n")
    with pytest.raises(SpecError, match="its format is something else") as info:
        Scene.from_spec(SceneSpec(file=str(other)), tmp_path)
    assert "SECRET" not in str(info.value) and info.value.path == "scene.file"
    version = tmp_path / "v2.yaml"
    version.write_text("format: casplan-scene-v2\n")
    with pytest.raises(SpecError, match="got 'casplan-scene-v2'"):
        Scene.load(version)


def test_robot_paths_and_names(tmp_path):
    with pytest.raises(RobotModelError, match="URDF file not found"):
        Robot.load(tmp_path / "robot.urdf")
    with pytest.raises(RobotModelError, match="URDF file not found"):
        Robot.load(str(tmp_path / "robot.urdf"))
    with pytest.raises(RobotModelError, match="is a folder"):
        Robot.load(tmp_path)
    assert Robot.load("Panda").name == "panda"


def test_the_reader_api(tmp_path):
    path = tmp_path / "d.json"
    path.write_text('{"a": [1, 2]}')
    assert read_document(path, "document") == {"a": [1, 2]}
    assert read_document(b"a: [1, 2]", "document") == {"a": [1, 2]}
    with pytest.raises(SpecError, match="may have at most 10 bytes") as info:
        read_document(path, "document", where="x.file", limits=Limits(max_bytes=10))
    assert info.value.path == "x.file"
    with pytest.raises(SpecError, match=r"give a \.json document"):
        read_document(tmp_path, "document", suffixes=(".json",))
    with pytest.raises(SpecError) as info:
        read_document('{"a": {"b": 1, "b": 2}}', "document", prefix="f.json")
    assert info.value.path == "f.json: a"
    with pytest.raises(SpecError, match="a tag"):
        read_document("a: !!python/object/apply:os.system [ls]", "document")
    with pytest.raises(SpecError, match="more than 5 keys in a mapping"):
        read_document(json.dumps({str(i): i for i in range(6)}), "d", limits=Limits(max_keys=5))
    with pytest.raises(SpecError, match="lone surrogate at offset 3"):
        read_document("a: \ud800", "document")
    with pytest.raises(SpecError, match="YAML document may have at most 8"):
        read_document("a: [1, 2, 3]", "d", limits=Limits(max_yaml_bytes=8))


def test_the_cli_prints_one_line_for_a_bomb(tmp_path, capsys):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(_bomb(10, 9, "data"))
    assert main(["check", str(bomb)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "aliases are expanded" in err


TOKENS = st.sampled_from(
    ["{", "}", "[", "]", ":", ", ", "\n", "  ", "- ", "&a ", "*a", "!!", "<<: ", '"', "'", "#",
     "1e5", "true", "n_steps", "basic_info", "costs", "-1", "\t", "? ", "|", ">", "%YAML", "---"]
)


@settings(max_examples=150, deadline=None)
@given(parts=st.lists(st.one_of(TOKENS, st.text(max_size=4)), max_size=40))
def test_random_yaml_raises_only_spec_errors(parts):
    text = "".join(parts)
    try:
        load_spec(text + "\n" + BASE if text.strip() else BASE)
    except SpecError as err:
        assert "\n" not in str(err)


@settings(max_examples=60, deadline=None)
@given(cut=st.integers(0, 400), junk=st.text(max_size=3))
def test_truncated_and_corrupted_json_raise_only_spec_errors(cut, junk):
    text = json.dumps({**TUTORIAL_REQUEST, "init_info": {"type": "straight_line",
                                                        "endpoint": JOINT_TARGET}})
    try:
        load_spec(text[:cut] + junk + text[cut:][len(junk):])
    except SpecError as err:
        assert "\n" not in str(err)


def test_devices_are_not_read():
    with pytest.raises(SpecError, match="/dev/zero is not a regular file"):
        read_document(Path("/dev/zero"), "spec file")

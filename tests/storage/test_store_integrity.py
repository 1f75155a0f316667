"""A damaged store is never called valid: ``dogm validate`` (``--deep`` where bytes must be
read) names the array, scene and window of every missing or corrupt chunk and exits 1; the
other scenes are not reported. Each case damages a copy of the reference store."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from data_schemas import v1
from tests.fixtures.cli import run_cli

#: a chunk of each kind in the reference store (2 scenes, 3 windows each)
INPUTS_W1 = "windows/inputs/c/1/0/0/0/0"
FLOW_W4 = "windows/flow/c/4/0/0/0/0"
STATES_K3 = "scenes/synth-0001/states/c/3/0/0/0"
GRID_POSE = "scenes/synth-0002/grid_pose/c/0/0"


def _delete(rel: str) -> Callable[[Path], None]:
    return lambda store: (store / rel).unlink()


def _random_bytes(rel: str) -> Callable[[Path], None]:
    def damage(store: Path) -> None:
        size = (store / rel).stat().st_size
        (store / rel).write_bytes(os.urandom(size))

    return damage


def _truncate(rel: str) -> Callable[[Path], None]:
    def damage(store: Path) -> None:
        data = (store / rel).read_bytes()
        (store / rel).write_bytes(data[: len(data) // 2])

    return damage


def _flip_last_byte(rel: str) -> Callable[[Path], None]:
    def damage(store: Path) -> None:
        data = bytearray((store / rel).read_bytes())
        data[-1] ^= 0x01
        (store / rel).write_bytes(bytes(data))

    return damage


def _edit_json(rel: str, edit: Callable[[dict], object]) -> Callable[[Path], None]:
    def damage(store: Path) -> None:
        doc = json.loads((store / rel).read_text())
        edit(doc)
        (store / rel).write_text(json.dumps(doc))

    return damage


#: case -> (damage, --deep, the location reported, what its message says)
CASES: dict[str, tuple[Callable[[Path], None], bool, str, str]] = {
    "deleted window chunk": (
        _delete(FLOW_W4),
        False,
        "windows/flow[4]",
        "chunk c/4/0/0/0/0 (window 4 of scene synth-0002) is missing",
    ),
    "deleted scene chunk": (
        _delete(STATES_K3),
        False,
        "scenes/synth-0001/states[3]",
        "chunk c/3/0/0/0 (keyframe 3) is missing",
    ),
    "random bytes in a scene chunk": (
        _random_bytes(STATES_K3),
        True,
        "scenes/synth-0001/states[3]",
        "chunk c/3/0/0/0 (keyframe 3) is corrupt: CRC32",
    ),
    "random bytes in a window chunk (values read)": (
        _random_bytes(INPUTS_W1),
        False,
        "windows/inputs[1]",
        "unreadable chunk c/1/0/0/0/0 (window 1 of scene synth-0001)",
    ),
    "random bytes in a window chunk (deep)": (
        _random_bytes(INPUTS_W1),
        True,
        "windows/inputs[1]",
        "chunk c/1/0/0/0/0 (window 1 of scene synth-0001) is corrupt",
    ),
    "one flipped bit in a window chunk": (
        _flip_last_byte(FLOW_W4),
        True,
        "windows/flow[4]",
        "is corrupt: CRC32",
    ),
    "a chunk cut in half": (
        _truncate(GRID_POSE),
        True,
        "scenes/synth-0002/grid_pose",
        "chunk c/0/0 is corrupt",
    ),
    "an array of the wrong shape": (
        _edit_json("windows/inputs/zarr.json", lambda d: d.update(shape=[6, 3, 6, 240, 120])),
        False,
        "windows/inputs",
        "dimension 'col' has length 120, expected 240",
    ),
    "a shape that is not a list of numbers": (
        _edit_json("windows/inputs/zarr.json", lambda d: d.update(shape="abc")),
        False,
        "windows/inputs",
        "shape 'abc' is not a list of lengths >= 0",
    ),
    "a root that is an array": (
        _edit_json("zarr.json", lambda d: d.update(node_type="array")),
        False,
        "zarr.json",
        "node_type 'array', zarr_format 3: the root of a dogm-flow store is a zarr v3 group",
    ),
    "a root zarr.json that is not JSON": (
        lambda store: (store / "zarr.json").write_text("{trunc"),
        False,
        "zarr.json",
        "unreadable (Expecting property name",
    ),
    "a malformed checksum record": (
        _edit_json(
            "scenes/synth-0002/zarr.json",
            lambda d: d["attributes"][v1.CHECKSUM_ATTRIBUTE]["windows"].pop("flow"),
        ),
        False,
        f"scenes/synth-0002/attributes/{v1.CHECKSUM_ATTRIBUTE}",
        "'windows' must list the arrays",
    ),
    "regen-flow interrupted in its swap": (
        lambda store: (store / "regen.journal.json").write_text('{"arrays": []}'),
        False,
        "regen.journal.json",
        "dogm regen-flow was interrupted while swapping arrays in",
    ),
}


@pytest.fixture()
def store(reference: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "s.zarr"
    shutil.copytree(reference, copy)
    return copy


@pytest.mark.parametrize("case", list(CASES))
def test_damage_is_found_and_named(case: str, store: Path) -> None:
    damage, deep, location, message = CASES[case]
    damage(store)
    result = run_cli("validate", store, "--json", *(["--deep"] if deep else []))
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    problems = json.loads(result.stdout)
    found = [p for p in problems if p["location"] == location and p["severity"] == "error"]
    assert found and any(message in p["message"] for p in found), problems
    # only what was damaged is reported: no location of the other scene's windows or group
    other = "synth-0002" if "synth-0001" in location or "[1]" in location else "synth-0001"
    if location.startswith(("windows/", "scenes/")):
        assert not any(other in p["message"] or other in p["location"] for p in problems)
    # and the plain text report says how many
    text = run_cli("validate", store, *(["--deep"] if deep else [])).output
    assert "problem(s) in" in text and "Traceback" not in text


def test_an_undamaged_store_is_valid_deep(store: Path) -> None:
    result = run_cli("validate", store, "--deep")
    assert result.exit_code == 0, result.output
    assert "valid (schema v1, every chunk read)" in " ".join(result.output.split())


def test_a_store_without_checksums_validates_with_a_note(store: Path) -> None:
    """Stores written before the checksums: no error, a note per scene; --deep decodes
    every chunk instead, and still finds bytes that do not decode."""
    for scene in ("synth-0001", "synth-0002"):
        _edit_json(
            f"scenes/{scene}/zarr.json", lambda d: d["attributes"].pop(v1.CHECKSUM_ATTRIBUTE)
        )(store)
    (store / "windows/instance_dynamic/c/0/0").unlink()  # an all-false chunk old writers skip
    for deep in ([], ["--deep"]):
        result = run_cli("validate", store, "--json", *deep)
        assert result.exit_code == 0, result.output
        notes = json.loads(result.stdout)
        assert [p["location"] for p in notes] == ["scenes/synth-0001", "scenes/synth-0002"]
        assert all(
            p["severity"] == "note" and "no checksums recorded" in p["message"] for p in notes
        )
    _random_bytes(STATES_K3)(store)
    problems = json.loads(run_cli("validate", store, "--json", "--deep").stdout)
    assert any(
        p["location"] == "scenes/synth-0001/states[3]" and "unreadable chunk" in p["message"]
        for p in problems
    ), problems


@pytest.mark.parametrize("case", ["a file", "an interrupted creation"])
def test_validate_says_what_is_there_instead_of_a_store(case: str, tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    if case == "a file":
        path.write_text("x")
        message = "is a file, not a store folder"
    else:
        (tmp_path / "s.zarr.creating").mkdir()
        message = "no store: its creation was interrupted"
    result = run_cli("validate", path)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert message in " ".join(result.output.split())

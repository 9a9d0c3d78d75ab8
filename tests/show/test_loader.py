"""Loader behaviour beyond the corpus: regressions of bugs found while testing it.

Each test names the bug it pins: a crash other than ShowFileError, a wrong line, a message that did
not say what was expected, or a hang.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from showctl.errors import ShowFileError
from showctl.show import load_show, load_show_dict
from showctl.show.errors import MAX_ERRORS

from ._corpus import BASE

HEAD = """version: 1
drones: 3
graph: {kind: ring}
formations:
  - {t: 0, offsets: [[0, 0], [4, 0], [0, 4]]}
"""


def errors_of(over: dict[str, Any] | None = None, **kw: Any) -> list[str]:
    raw = copy.deepcopy(BASE)
    raw.update(over or {})
    raw.update(kw)
    with pytest.raises(ShowFileError) as info:
        load_show_dict(raw, path="<t>")
    return info.value.messages


def file_errors(tmp_path: Path, text: str) -> list[str]:
    p = tmp_path / "show.yaml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ShowFileError) as info:
        load_show(p)
    return [m.replace(str(p), "F") for m in info.value.messages]


def test_base_is_valid() -> None:
    assert load_show_dict(copy.deepcopy(BASE)).n == 3


# --------------------------------------------------------------------------- sizes and hangs


def test_astronomic_drone_count_is_an_error_not_an_out_of_memory() -> None:
    # was: drones: 10**30 with a shape allocated (10**30, 3) and the process was killed
    shape = [{"t": 0, "shape": {"kind": "circle", "radius_m": 5}}]
    (msg,) = errors_of(drones=10**30, formations=shape)
    assert msg.startswith("<t>: drones: expected a number <= 100000")


def test_huge_shape_is_an_error_not_a_kdtree_crash() -> None:
    # was: ValueError from cKDTree (inf coordinates after radius * cos overflowed)
    for kind, key in (("circle", "radius_m"), ("grid", "spacing_m"), ("sphere", "radius_m")):
        shape = [{"t": 0, "shape": {"kind": kind, key: 1e308}}]
        (msg,) = errors_of(formations=shape, graph={"kind": "knn"})
        assert f"formations[0].shape.{key}: expected a shape within 1e+06 m" in msg


def test_huge_offsets_are_an_error_not_a_kdtree_crash() -> None:
    rows = [[1e308, 0], [-1e308, 0], [0, 1]]
    (msg,) = errors_of(formations=[{"t": 0, "offsets": rows}], graph={"kind": "knn"})
    assert "formations[0].offsets[0]: expected coordinates within 1e+06 m" in msg


def test_complete_graph_of_many_drones_is_refused_before_building_n_squared_edges() -> None:
    shape = [{"t": 0, "shape": {"kind": "grid", "spacing_m": 3}}]
    (msg,) = errors_of(drones=5000, formations=shape, graph={"kind": "complete"})
    assert "graph.kind: expected at most 2000 drones for a complete graph" in msg


@pytest.mark.timeout(60)  # a hang guard, not a speed target (10**8 nodes took minutes before)
def test_alias_bomb_is_refused(tmp_path: Path) -> None:
    # was: 10**7 nodes expanded in 35 s; 10**9 would exhaust memory
    lines = ["a0: &a0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"]
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    (msg,) = file_errors(tmp_path, HEAD + "\n".join(lines) + "\nduration_s: 10\n")
    assert "aliases expand to far more nodes than the file holds" in msg


def test_aliases_and_merge_keys_of_normal_size_still_work(tmp_path: Path) -> None:
    text = HEAD.replace("graph: {kind: ring}", "base: &g {kind: ring}\ngraph:\n  <<: *g\n  k: 2")
    msgs = file_errors(tmp_path, text + "duration_s: 10\n")
    # only the unknown helper key is wrong; the merge itself was understood
    assert len(msgs) == 1 and msgs[0].startswith("F:3: base: unknown key 'base' (expected one of")


def test_errors_are_capped(tmp_path: Path) -> None:
    rows = "\n".join(f"  - {{t: {i}, offsets: [[0, 0]]}}" for i in range(1, 200))
    msgs = file_errors(tmp_path, HEAD + rows + "\nduration_s: 1000\n")
    assert len(msgs) == MAX_ERRORS + 1
    assert msgs[-1].startswith("F: ... and ") and msgs[-1].endswith(" more errors")


def test_messages_stay_short_for_huge_values() -> None:
    (msg,) = errors_of(name=list(range(100_000)))
    assert len(msg) < 200 and "expected a string" in msg


# --------------------------------------------------------------------------- types


@pytest.mark.parametrize(
    ("over", "want"),
    [
        ({"duration_s": "10"}, "duration_s: expected a number, got '10'"),
        ({"version": True}, "version: expected 1 (the only show-file version), got True"),
        ({"version": 1.0}, "version: expected 1 (the only show-file version), got 1.0"),
        ({"drones": True}, "drones: expected a drone count (integer >= 1)"),
        ({"drones": "3"}, "drones: expected a drone count (integer >= 1)"),
        ({"altitude_m": False}, "altitude_m: expected a number, got False"),
        ({"graph": {"kind": "knn", "k": 2.0}}, "graph.k: expected an integer, got 2.0"),
        (
            {"controller": {"anchoring": {"enabled": "yes"}}},
            "controller.anchoring.enabled: expected true or false, got 'yes'",
        ),
        (
            {"formations": [{"t": 0, "offsets": [["1", 0], [4, 0], [0, 4]]}]},
            "formations[0].offsets[0][0]: expected a number, got '1'",
        ),
        ({"duration_s": 10**400}, "duration_s: expected a number of sensible size"),
    ],
)
def test_no_lax_coercion(over: dict[str, Any], want: str) -> None:
    # was: '10', true, 1.0 and 'yes' were silently coerced by pydantic's lax mode
    (msg,) = errors_of(over)
    assert msg == f"<t>: {want}" or msg.startswith(f"<t>: {want}"), msg


def test_exponent_floats_without_a_dot_are_numbers(tmp_path: Path) -> None:
    # PyYAML reads 1e3 as a string; with strict types it must be a number, not an error
    p = tmp_path / "s.yaml"
    p.write_text(HEAD + "duration_s: 1e3\naltitude_m: 5E+0\n", encoding="utf-8")
    show = load_show(p)
    assert show.duration_s == 1000.0 and show.altitude_m == 5.0


def test_union_errors_name_only_the_member_meant() -> None:
    # was: "drones: expected an integer, got [...]" next to the real error
    entries = [{"id": 1}, {"id": 2, "sysd": 2}, {"id": 3}]
    assert errors_of(drones=entries) == [
        "<t>: drones[1].sysd: unknown key 'sysd' (did you mean 'sysid'?)"
    ]
    rgb = [[255, 0, 0], [0, 255, "x"], [0, 0, 255]]
    assert errors_of(lights=[{"t": 0, "rgb": rgb}]) == [
        "<t>: lights[0].rgb[1][2]: expected an integer, got 'x'"
    ]
    pinned = {"anchoring": {"pinned": "some"}}
    assert errors_of(controller=pinned) == [
        "<t>: controller.anchoring.pinned: expected 'all' or a list of drone numbers, got 'some'"
    ]


def test_non_string_keys(tmp_path: Path) -> None:
    # was: "[1]: Keys should be strings, got 1" on line 1 (as if 1 were a list index)
    assert file_errors(tmp_path, HEAD + "duration_s: 10\n1: x\n") == [
        "F:7: ['1']: unknown key '1' (expected one of: version, name, drones, initial, graph, "
        "controller, limits, formations, motions, lights, duration_s, altitude_m, origin, safety)"
    ]
    (msg,) = errors_of(cast(dict[str, Any], {1: "x"}))  # a non-string key, on purpose
    assert "expected a string key, got 1" in msg


def test_keys_with_newlines_keep_errors_on_one_line() -> None:
    (msg,) = errors_of({"bad\nkey": 1})
    assert "\n" not in msg and "unknown key 'bad\\nkey'" in msg


@pytest.mark.parametrize(
    ("value", "want"),
    [
        ("2020-02-30", "cannot read '2020-02-30' as a timestamp"),
        ("!!int abc", "cannot read 'abc' as an int"),
        ("!!float abc", "cannot read 'abc' as a float"),
        ("!!timestamp foo", "cannot read 'foo' as a timestamp"),
        ("!!bool maybe", "cannot read 'maybe' as a bool"),
        ("!!int", "cannot read '' as an int"),  # IndexError inside PyYAML (hypothesis)
        ("!!float", "cannot read '' as a float"),
        ("!foo {a: 1}", "unsupported tag '!foo'"),
        ("!!set {a, b}", "unsupported tag"),
    ],
)
def test_yaml_scalar_constructor_crashes_become_errors_with_a_line(
    tmp_path: Path, value: str, want: str
) -> None:
    # was: ValueError / AttributeError / KeyError out of PyYAML's constructors
    (msg,) = file_errors(tmp_path, HEAD + f"name: {value}\nduration_s: 10\n")
    assert msg.startswith("F:6: YAML error: ") and want in msg, msg


# --------------------------------------------------------------------------- all errors at once


def test_schema_and_cross_check_errors_are_reported_together() -> None:
    msgs = errors_of(
        limits={"max_speed_m_s": -1},
        initial=[[0, 0]],
        formations=[{"t": 0, "offsets": [[0, 0], [4, 0], [0, 4]]}, {"t": 20, "offsets": [[0, 0]]}],
    )
    assert sorted(msgs) == sorted(
        [
            "<t>: limits.max_speed_m_s: expected a number > 0, got -1",
            "<t>: initial: expected 3 rows (one per drone), got 1",
            "<t>: formations[1].t: expected a time <= duration_s (10), got 20",
            "<t>: formations[1].offsets: expected 3 rows (one per drone), got 1",
        ]
    )


def test_cross_checks_that_depend_on_a_broken_value_stay_silent() -> None:
    # the kind is wrong: "edges are for kind explicit" (against the default kind) would mislead
    assert errors_of(graph={"kind": "star", "edges": [[1, 2]]}) == [
        "<t>: graph.kind: expected one of 'explicit', 'directed-ring', 'ring', 'complete' or "
        "'knn', got 'star'"
    ]
    # the origin is wrong: "expected an 'origin'" for the lat/lon fence would mislead
    fence = {"geofence": {"polygon_latlon": [[47.0, 8.0], [47.0, 8.1], [47.1, 8.0]]}}
    assert errors_of(origin={"lat": 99, "lon": 8}, safety=fence) == [
        "<t>: origin.lat: expected a number <= 90, got 99"
    ]
    # anchoring is wrong: connectivity is judged by it, so it is not judged at all
    msgs = errors_of(controller={"anchoring": {"enabled": "no"}}, graph={"kind": "directed-ring"})
    assert msgs == ["<t>: controller.anchoring.enabled: expected true or false, got 'no'"]


def test_duplicate_keys_and_cross_check_errors_are_reported_together(tmp_path: Path) -> None:
    text = (
        HEAD.replace("drones: 3", "drones: 3\ninitial: [[0, 0]]")
        + "duration_s: 10\nname: a\nname: b\n"
    )
    assert file_errors(tmp_path, text) == [
        "F:3: initial: expected 3 rows (one per drone), got 1",
        "F:9: name: duplicate key 'name' (first at line 8): expected each key once",
    ]


def test_failed_validation_leaves_the_input_untouched() -> None:
    raw = copy.deepcopy(BASE)
    raw["controller"] = {"k1": "x", "avoidance": {"rho_mn": 1}}
    raw["formations"] = [{"t": 0, "offsets": [[0, 0], [4, 0]]}]
    before = copy.deepcopy(raw)
    with pytest.raises(ShowFileError):
        load_show_dict(raw)
    assert raw == before


def test_unordered_light_keys_give_one_error_not_a_negative_fade_bound() -> None:
    lights = [{"t": 5, "rgb": [1, 2, 3]}, {"t": 2, "rgb": [1, 2, 3]}]
    assert errors_of(lights=lights) == [
        "<t>: lights[1].t: expected light times strictly increasing, got 2 after 5"
    ]


# --------------------------------------------------------------------------- other checks


def test_latlon_geofence_vertices_are_range_checked() -> None:
    fence = {"geofence": {"polygon_latlon": [[1e300, 0], [47.0, 8.1], [47.1, 8.0]]}}
    (msg,) = errors_of(origin={"lat": 47, "lon": 8}, safety=fence)
    assert "safety.geofence.polygon_latlon[0]: expected [lat, lon] degrees within" in msg


def test_latlon_geofence_lands_in_the_show_frame() -> None:
    fence = {"geofence": {"polygon_latlon": [[47.0, 8.0], [47.001, 8.0], [47.0, 8.001]]}}
    show = load_show_dict({**copy.deepcopy(BASE), "origin": {"lat": 47, "lon": 8}, "safety": fence})
    gf = show.safety.geofence
    assert gf is not None and gf.polygon_enu_m is not None
    np.testing.assert_allclose(gf.polygon_enu_m[0], [0, 0], atol=1e-6)
    assert 100 < gf.polygon_enu_m[1][1] < 120  # 0.001 deg of latitude north is ~111 m
    assert 60 < gf.polygon_enu_m[2][0] < 85  # 0.001 deg of longitude east at 47 N is ~76 m


def test_graph_connectivity_names_every_cut_off_drone() -> None:
    (msg,) = errors_of(
        drones=5,
        formations=[{"t": 0, "offsets": [[0, 0], [4, 0], [0, 4], [9, 9], [8, 8]]}],
        graph={"kind": "explicit", "edges": [[1, 2], [2, 1], [3, 2]]},
        controller={"anchoring": {"enabled": False}},
    )
    assert "drones 4, 5 cannot be reached from drone 1" in msg


def test_missing_and_directory_paths(tmp_path: Path) -> None:
    for p, want in ((tmp_path / "nope.yaml", "no such file"), (tmp_path, "is a directory")):
        with pytest.raises(ShowFileError) as info:
            load_show(p)
        (msg,) = info.value.messages
        assert msg == f"{p}: {want}: expected a show file (YAML)"


def test_one_drone_explicit_graph_may_have_no_edges() -> None:
    # was: "expected 'edges: [[i, j], ...]'" although a single drone can have no edge at all
    show = load_show_dict(
        {
            "version": 1,
            "drones": 1,
            "graph": {"kind": "explicit", "edges": []},
            "formations": [{"t": 0, "offsets": [[0, 0, 5]]}],
            "duration_s": 5,
        }
    )
    assert show.edges0.shape == (0, 2)


def test_errors_about_a_block_value_point_at_its_key(tmp_path: Path) -> None:
    text = HEAD.replace("graph: {kind: ring}", "graph:\n  kind: explicit\n  edges:\n    - [1, 2]")
    msgs = file_errors(
        tmp_path, text + "controller:\n  anchoring:\n    enabled: false\nduration_s: 9\n"
    )
    assert msgs == [
        "F:3: graph: expected a strongly connected graph: "
        "drones 2, 3 cannot be reached from drone 1"
    ]


def test_a_malformed_start_is_one_error_not_also_a_missing_start() -> None:
    # was: also "expected a start for every drone or for none, missing for drones [2]"
    entries = [
        {"id": 1, "start": [0, 0]},
        {"id": 2, "start": [1, 1, 1, 1]},
        {"id": 3, "start": [2, 2]},
    ]
    assert errors_of(drones=entries) == [
        "<t>: drones[1].start: expected 2 or 3 coordinates [x, y(, z)], got 4"
    ]


@pytest.mark.parametrize(
    ("over", "want"),
    [
        (
            {
                "formations": [
                    {"t": 0, "offsets": [[0, 0]] * 3},
                    {"t": 1e-300, "offsets": [[1, 0]] * 3},
                ]
            },
            "formations[1].t: expected keyframe times at least 0.001 s apart, got 1e-300 after 0",
        ),
        (
            {
                "formations": [
                    {"t": 0, "offsets": [[0, 0]] * 3, "hold_s": 2 - 1e-12},
                    {"t": 2, "offsets": [[1, 0]] * 3},
                ]
            },
            "formations[0].hold_s: expected hold_s < 2 (time to the next keyframe) by at least",
        ),
        (
            {"motions": [{"amplitude_m": [1, 0], "period_s": 1e-300}]},
            "motions[0].period_s: expected period_s >= 0.001, got 1e-300",
        ),
        (
            {"motions": [{"amplitude_m": [1, 0], "period_s": 2, "ramp_s": 1e-300}]},
            "motions[0].ramp_s: expected ramp_s 0 (abrupt) or >= 0.001, got 1e-300",
        ),
    ],
)
def test_intervals_the_reference_divides_by_are_not_vanishing(
    over: dict[str, Any], want: str
) -> None:
    # was: accepted, and the reference's hdot / hddot overflowed to inf and nan (hypothesis)
    (msg,) = errors_of(over)
    assert msg.startswith(f"<t>: {want}"), msg


def test_shortest_accepted_intervals_give_a_finite_reference() -> None:
    raw = copy.deepcopy(BASE)
    raw["formations"] = [
        {"t": 0, "offsets": [[0, 0], [4, 0], [0, 4]], "hold_s": 1 - 1e-3},
        {"t": 1, "offsets": [[1e5, 0], [4, 0], [0, 4]]},
        {"t": 1.001, "offsets": [[0, 0], [4, 0], [0, 4]]},
    ]
    raw["motions"] = [{"amplitude_m": [1e5, 0], "period_s": 1e-3, "ramp_s": 1e-3}]
    show = load_show_dict(raw)
    t = np.linspace(0, 10, 100_001)
    for arr in show.reference.sample(t):
        assert np.isfinite(arr).all()


def test_merge_keys_may_be_overridden_but_written_keys_not_repeated(tmp_path: Path) -> None:
    # was: "formations[1].t: duplicate key 't'" for a key overriding a merged one
    text = HEAD.replace(
        "  - {t: 0, offsets: [[0, 0], [4, 0], [0, 4]]}\n",
        "  - &kf {t: 0, offsets: [[0, 0], [4, 0], [0, 4]]}\n  - <<: *kf\n    t: 5\n",
    )
    p = tmp_path / "merge.yaml"
    p.write_text(text + "duration_s: 10\n", encoding="utf-8")
    show = load_show(p)
    assert [k.t_s for k in show.keyframes] == [0.0, 5.0]
    np.testing.assert_array_equal(show.keyframes[1].offsets_enu_m, show.keyframes[0].offsets_enu_m)
    again = text.replace("    t: 5\n", "    t: 5\n    t: 6\n")
    assert file_errors(tmp_path, again + "duration_s: 10\n") == [
        "F:8: formations[1].t: duplicate key 't' (first at line 7): expected each key once"
    ]


def test_the_issue_example_message_verbatim(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # issue 2: `shows/bad.yaml:12: formations[1].offsets: expected 3 rows (one per drone), got 2`
    (tmp_path / "shows").mkdir()
    lines = HEAD.splitlines() + ["  - t: 5", "    offsets:", "      - [0, 0]", "      - [1, 1]"]
    lines = lines[:3] + ["# padding"] * 5 + lines[3:]  # put formations[1].offsets on line 12
    (tmp_path / "shows" / "bad.yaml").write_text("\n".join(lines) + "\nduration_s: 10\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ShowFileError) as info:
        load_show("shows/bad.yaml")
    assert info.value.messages == [
        "shows/bad.yaml:12: formations[1].offsets: expected 3 rows (one per drone), got 2"
    ]


def test_every_required_key_has_an_expectation_for_its_missing_message() -> None:
    from showctl.show import schema as S
    from showctl.show.errors import REQUIRED_EXPECT

    models = [m for m in vars(S).values() if isinstance(m, type) and issubclass(m, S.BaseModel)]
    required = {k for m in models for k, f in m.model_fields.items() if f.is_required()}
    assert required <= set(REQUIRED_EXPECT), required - set(REQUIRED_EXPECT)


def test_heavy_but_honest_alias_reuse_loads(tmp_path: Path) -> None:
    # 200 drones, 60 keyframes sharing two anchored offset lists: ~100k nodes from ~10 kB of text
    a = "[" + ", ".join(f"[{i}, 0, 10]" for i in range(200)) + "]"
    b = "[" + ", ".join(f"[{i}, 5, 12]" for i in range(200)) + "]"
    frames = [f"  - {{t: 0, offsets: &a {a}}}", f"  - {{t: 1, offsets: &b {b}}}"]
    frames += [f"  - {{t: {t}, offsets: *{'a' if t % 2 == 0 else 'b'}}}" for t in range(2, 60)]
    text = "version: 1\ndrones: 200\ngraph: {kind: knn}\nformations:\n" + "\n".join(frames)
    p = tmp_path / "big.yaml"
    p.write_text(text + "\nduration_s: 60\n", encoding="utf-8")
    show = load_show(p)
    assert show.n == 200 and len(show.keyframes) == 60


def test_escape_beyond_unicode_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    # was: OverflowError / ValueError from PyYAML's scanner escaping load_show
    for esc in ("\\U99999999", "\\U00110000"):
        (msg,) = file_errors(tmp_path, f'version: 1\nname: "{esc}"\n')
        assert msg.startswith("F: YAML error: ") and "expected a valid escape" in msg, msg


def test_safety_thresholds_of_earlier_versions_are_refused_with_their_new_names() -> None:
    # #11: limits.max_* (what the controller commands) and safety.allowed_* (what preflight
    # allows) no longer share a name; a show written with the old safety names says what to write
    assert errors_of(safety={"max_vertical_speed_m_s": 2}) == [
        "<t>: safety.max_vertical_speed_m_s: renamed: write safety.allowed_vertical_speed_m_s "
        "(what preflight allows; limits.max_vertical_speed_m_s is what the controller may command)"
    ]
    assert errors_of(safety={"max_accel_m_s2": 3})[0].startswith(
        "<t>: safety.max_accel_m_s2: renamed: write safety.allowed_accel_m_s2 ")
    # the vehicle limits keep their names
    raw = copy.deepcopy(BASE)
    raw["limits"] = {"max_vertical_speed_m_s": 1.5}
    raw["safety"] = {"allowed_vertical_speed_m_s": 2.5}
    show = load_show_dict(raw, path="<t>")
    assert show.limits.max_vertical_speed_m_s == 1.5
    assert show.safety.allowed_vertical_speed_m_s == 2.5

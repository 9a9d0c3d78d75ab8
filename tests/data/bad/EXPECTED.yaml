# The broken-show corpus: every file here has one defect (named on its first line) unless it is
# one of the several_* files, and must fail to load with exactly these errors, in this order.
#   line:    the line printed after FILE: (null: the file has no line, e.g. a binary file)
#   path:    the field path printed after the line (null: a file-level or YAML error, no path)
#   message: a substring of the rest of the message (what was expected, what was found)
# tests/show/test_corpus.py checks every entry through load_show, typer's CliRunner and a real
# `showctl validate` subprocess, and that every file of this folder has an entry.

version_2.yaml:
  - {line: 2, path: version, message: "expected 1 (the only show-file version), got 2"}
version_missing.yaml:
  - {line: 2, path: (top level), message: "missing required key 'version': expected version: 1"}
version_string.yaml:
  - {line: 2, path: version, message: "got '1'"}
initial_rows.yaml:
  - {line: 5, path: initial, message: "expected 3 rows (one per drone), got 2"}
offsets_rows.yaml:
  - {line: 17, path: "formations[1].offsets", message: "expected 3 rows (one per drone), got 2"}
amplitude_rows.yaml:
  - {line: 20, path: "motions[0].amplitude_m", message: "expected 3 rows (one per drone), got 2"}
phase_count.yaml:
  - {line: 22, path: "motions[0].phase_deg", message: "expected 3 phases (one per drone), got 2"}
rgb_rows.yaml:
  - {line: 20, path: "lights[0].rgb", message: "expected [r, g, b] or 3 rows (one per drone), got 2 rows"}
inf_gain.yaml:
  - {line: 10, path: controller.k1, message: "expected a finite number, got inf"}
nan_offset.yaml:
  - {line: 16, path: "formations[0].offsets[1][0]", message: "expected a finite number, got nan"}
neg_inf_duration.yaml:
  - {line: 18, path: duration_s, message: "expected a finite number, got -inf"}
row_1coord.yaml:
  - {line: 5, path: "initial[1]", message: "expected 2 or 3 coordinates [x, y(, z)], got 1"}
row_4coord.yaml:
  - {line: 17, path: "formations[1].offsets[2]", message: "expected 2 or 3 coordinates [x, y(, z)], got 4"}
keyframe_decreasing.yaml:
  - {line: 18, path: "formations[2].t", message: "expected keyframe times strictly increasing, got 5 after 10"}
keyframe_equal_times.yaml:
  - {line: 17, path: "formations[1].t", message: "strictly increasing, got 0 after 0"}
keyframe_beyond_duration.yaml:
  - {line: 17, path: "formations[1].t", message: "expected a time <= duration_s (30), got 40"}
edge_out_of_range.yaml:
  - {line: 11, path: "graph.edges[2]", message: "expected drone numbers 1..3, got 4"}
edge_zero.yaml:
  - {line: 8, path: "graph.edges[3]", message: "expected drone numbers 1..3, got 0"}
self_loop.yaml:
  - {line: 10, path: "graph.edges[1]", message: "self-loop [2, 2]"}
duplicate_edge.yaml:
  - {line: 8, path: "graph.edges[3]", message: "expected each edge once, got [2, 1] again"}
edge_three_numbers.yaml:
  - {line: 8, path: "graph.edges[1]", message: "expected an edge [i, j] (i receives from j), got 3 numbers"}
not_strongly_connected.yaml:
  - {line: 6, path: graph, message: "expected a strongly connected graph: drone 3 cannot be reached from drone 1"}
not_strongly_connected_chain.yaml:
  - {line: 6, path: graph, message: "drone 1 cannot be reached from drones 2, 3"}
anchored_unreachable.yaml:
  - {line: 6, path: graph, message: "expected every drone to reach a pinned drone: drone 3 receives nothing"}
rho_min_ge_d.yaml:
  - {line: 12, path: controller.avoidance.d, message: "expected d > rho_min (3), got 3"}
rho_min_zero.yaml:
  - {line: 12, path: controller.avoidance.rho_min, message: "expected a number > 0, got 0"}
limit_zero.yaml:
  - {line: 14, path: limits.max_speed_m_s, message: "expected a number > 0, got 0"}
limit_negative.yaml:
  - {line: 16, path: limits.max_accel_m_s2, message: "expected a number > 0, got -4"}
rgb_over_255.yaml:
  - {line: 20, path: "lights[0].rgb", message: "expected [r, g, b] with each 0..255, got [256, 0, 0]"}
rgb_negative.yaml:
  - {line: 20, path: "lights[0].rgb[1]", message: "0..255, got [0, -1, 0]"}
rgb_two_values.yaml:
  - {line: 20, path: "lights[0].rgb", message: "expected [r, g, b] with each 0..255, got [255, 0]"}
rgb_float.yaml:
  - {line: 20, path: "lights[0].rgb[1]", message: "expected an integer, got 127.5"}
unknown_top_key.yaml:
  - {line: 14, path: limts, message: "unknown key 'limts' (did you mean 'limits'?)"}
unknown_nested_key.yaml:
  - {line: 12, path: controller.avoidance.rho_mn, message: "did you mean 'rho_min'?"}
unknown_keyframe_key.yaml:
  - {line: 17, path: "formations[1].hold", message: "did you mean 'hold_s'?"}
unknown_key_far.yaml:
  - {line: 19, path: colour_scheme, message: "unknown key 'colour_scheme' (expected one of: version, name, drones"}
yaml_syntax.yaml:
  - {line: 11, path: null, message: "YAML syntax error: mapping values are not allowed here: expected aligned indentation"}
yaml_tab.yaml:
  - {line: 11, path: null, message: "expected spaces for indentation (YAML forbids tabs)"}
yaml_unclosed_flow.yaml:
  - {line: 6, path: null, message: "expected ',' or ']', but got '<scalar>' (while parsing a flow sequence started on line 5)"}
yaml_undefined_alias.yaml:
  - {line: 5, path: null, message: "found undefined alias 'rows': expected an anchor &name before its alias *name"}
yaml_unterminated_quote.yaml:
  - {line: 3, path: null, message: "found unexpected end of stream (while scanning a quoted scalar): expected a closing quote"}
multi_document.yaml:
  - {line: 19, path: null, message: "expected a single document"}
empty.yaml:
  - {line: 1, path: null, message: "file is empty: expected a YAML mapping (a show)"}
comments_only.yaml:
  - {line: 1, path: null, message: "file is empty"}
binary.yaml:
  - {line: null, path: null, message: "binary file: expected a UTF-8 text YAML show file"}
not_utf8.yaml:
  - {line: 3, path: null, message: "(0xe9) is not UTF-8"}
control_char.yaml:
  - {line: 3, path: null, message: "character #x0007 is not allowed in YAML"}
top_list.yaml:
  - {line: 2, path: null, message: "expected a mapping (a show) at the top level, got a list"}
top_null.yaml:
  - {line: 2, path: null, message: "expected a mapping (a show) at the top level, got null"}
only_document_marker.yaml:
  - {line: 1, path: null, message: "file is empty: expected a YAML mapping (a show)"}
top_scalar.yaml:
  - {line: 2, path: null, message: "expected a mapping (a show) at the top level, got a string"}
duplicate_key.yaml:
  - {line: 19, path: duration_s, message: "duplicate key 'duration_s' (first at line 18)"}
duplicate_nested_key.yaml:
  - {line: 11, path: controller.k1, message: "duplicate key 'k1' (first at line 10)"}
k1_without_k2.yaml:
  - {line: 9, path: controller, message: "expected both k1 and k2 (or gains: auto), 'k2' is missing"}
k2_without_k1.yaml:
  - {line: 9, path: controller, message: "'k1' is missing"}
auto_with_k1.yaml:
  - {line: 11, path: controller.gains, message: "expected no k1/k2 with gains: auto"}
gains_invalid.yaml:
  - {line: 12, path: controller.gains, message: "expected one of 'manual' or 'auto', got 'automatic'"}
wrong_type_string.yaml:
  - {line: 18, path: duration_s, message: "expected a number, got 'thirty'"}
wrong_type_quoted_number.yaml:
  - {line: 10, path: controller.k1, message: "expected a number, got '0.85'"}
bool_drones.yaml:
  - {line: 4, path: drones, message: "expected a drone count (integer >= 1) or a list of {id, sysid, start}, got True"}
float_drones.yaml:
  - {line: 4, path: drones, message: "got 3.5"}
bool_for_flag_string.yaml:
  - {line: 13, path: controller.anchoring.enabled, message: "expected true or false, got 'no'"}
graph_kind_invalid.yaml:
  - {line: 7, path: graph.kind, message: "expected one of 'explicit', 'directed-ring', 'ring', 'complete' or 'knn', got 'star'"}
shape_no_radius.yaml:
  - {line: 17, path: "formations[1].shape", message: "expected 'radius_m' for shape circle"}
shape_kind_invalid.yaml:
  - {line: 17, path: "formations[1].shape.kind", message: "got 'heart'"}
offsets_and_shape.yaml:
  - {line: 17, path: "formations[1]", message: "expected exactly one of 'offsets' or 'shape'"}
hold_too_long.yaml:
  - {line: 16, path: "formations[0].hold_s", message: "expected hold_s < 10 (time to the next keyframe) by at least 0.001 s, got 10"}
fade_too_long.yaml:
  - {line: 21, path: "lights[1].fade_s", message: "expected fade_s <= 5 (time since the previous colour), got 8"}
light_times_order.yaml:
  - {line: 21, path: "lights[1].t", message: "expected light times strictly increasing, got 2 after 5"}
polygon_latlon_no_origin.yaml:
  - {line: 21, path: safety.geofence.polygon_latlon, message: "expected an 'origin' in the show"}
origin_lat_range.yaml:
  - {line: 19, path: origin.lat, message: "expected a number <= 90, got 95"}
bad_date.yaml:
  - {line: 18, path: null, message: "cannot read '2020-13-45' as a timestamp"}
bad_int_tag.yaml:
  - {line: 4, path: null, message: "cannot read 'three' as an int"}
python_tag.yaml:
  - {line: 3, path: null, message: "unsupported tag"}
recursive_alias.yaml:
  - {line: 5, path: null, message: "recursive alias"}
alias_bomb.yaml:
  - {line: 4, path: null, message: "aliases expand to far more nodes than the file holds"}
drone_ids.yaml:
  - {line: 6, path: "drones[1].id", message: "expected id 2 (drones are numbered 1..N in order), got 3"}
  - {line: 7, path: "drones[2].id", message: "expected id 3 (drones are numbered 1..N in order), got 2"}
duplicate_sysid.yaml:
  - {line: 7, path: "drones[2].sysid", message: "expected a unique sysid per network, 2 is also drone 2"}
drones_zero.yaml:
  - {line: 4, path: drones, message: "expected a number >= 1, got 0"}
too_many_drones.yaml:
  - {line: 4, path: drones, message: "expected a number <= 100000, got 1000000"}
explicit_no_edges.yaml:
  - {line: 6, path: graph, message: "expected 'edges: [[i, j], ...]' for kind explicit"}
edges_on_ring.yaml:
  - {line: 8, path: graph.edges, message: "expected no edges for graph kind ring"}
pinned_out_of_range.yaml:
  - {line: 13, path: controller.anchoring.pinned, message: "expected drone numbers 1..3, got 4"}
motion_t_end_before_start.yaml:
  - {line: 19, path: "motions[0].t_end_s", message: "expected t_end_s > t_start_s (10), got 5"}
ramp_too_long.yaml:
  - {line: 19, path: "motions[0].ramp_s", message: "expected ramp_s <= 5 (half the active time), got 6"}
offsets_not_list.yaml:
  - {line: 17, path: "formations[1].offsets", message: "expected a list, got 5"}
start_and_initial.yaml:
  - {line: 8, path: initial, message: "expected start positions in 'initial' or in drones[].start, not both"}
coord_too_far.yaml:
  - {line: 17, path: "formations[1].offsets[2]", message: "expected coordinates within 1e+06 m of the show origin, got 1e+07"}
controller_scalar.yaml:
  - {line: 9, path: controller, message: "expected a mapping, got 5"}
formations_empty.yaml:
  - {line: 15, path: formations, message: "expected at least 1 item(s), got []"}
formations_missing.yaml:
  - {line: 2, path: (top level), message: "missing required key 'formations': expected a list of keyframes"}
negative_time.yaml:
  - {line: 16, path: "formations[0].t", message: "expected a number >= 0, got -1"}
initial_rows_block.yaml:
  - {line: 5, path: initial, message: "expected 3 rows (one per drone), got 2"}
drones_start_block.yaml:
  - {line: 4, path: drones, message: "expected a start for every drone or for none, missing for drone 2"}
motion_start_after_end.yaml:
  - {line: 21, path: "motions[0].t_start_s", message: "expected t_start_s < duration_s (30), got 35"}
keyframe_block_missing_t.yaml:
  - {line: 17, path: "formations[1]", message: "missing required key 't': expected the time it is reached, s (>= 0)"}
several_errors.yaml:
  - {line: 2, path: version, message: "expected 1 (the only show-file version), got 3"}
  - {line: 5, path: initial, message: "expected 3 rows (one per drone), got 2"}
  - {line: 12, path: controller.avoidance.rho_mn, message: "did you mean 'rho_min'?"}
  - {line: 17, path: "formations[1].t", message: "expected a time <= duration_s (30), got 40"}
several_cross_errors.yaml:
  - {line: 5, path: initial, message: "expected 3 rows (one per drone), got 2"}
  - {line: 8, path: "graph.edges[1]", message: "self-loop [2, 2]"}
  - {line: 12, path: controller.avoidance.d, message: "expected d > rho_min (4), got 3"}
  - {line: 17, path: "formations[1].t", message: "expected a time <= duration_s (30), got 40"}
  - {line: 17, path: "formations[1].offsets", message: "expected 3 rows (one per drone), got 2"}

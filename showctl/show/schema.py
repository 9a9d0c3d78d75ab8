"""The show file v1 as pydantic models: the one place the YAML's shape and units are declared.

These models check types, ranges and unknown keys. Cross-field checks (row counts against the drone
count, keyframe order, graph connectivity) live in ``showctl.show.build``. ``showctl schema``
prints ``ShowFile.model_json_schema()``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator
from pydantic_core import PydanticCustomError

Row = list[float]
"""One point: 2 (x, y) or 3 (x, y, z) coordinates, show frame ENU, m."""

Rows = list[Row]
"""One point per drone, in drone order."""

MAX_DRONES = 100_000
"""Largest swarm a show may declare (a typo guard: a show of 10**9 drones exhausts memory)."""

PosFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]


def _number_or_auto(v: Any) -> Any:
    """A number, or the string ``auto``; anything else reads as a bad number (one message)."""
    if v == "auto" and isinstance(v, str):
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PydanticCustomError("float_type", "Input should be a valid number or auto")
    try:
        float(v)
    except OverflowError:
        raise PydanticCustomError(
            "float_type", "Input should be a number of sensible size"
        ) from None
    return v


class _Model(BaseModel):
    # strict: a string is not a number ("10"), a bool is not an integer (true), 2.0 is not an id;
    # YAML already gives numbers and booleans their types
    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, populate_by_name=True, strict=True
    )


class DroneEntry(_Model):
    """One drone of a ``drones:`` list."""

    id: Annotated[int, Field(ge=1, description="1-based drone number; must equal its position")]
    sysid: (
        Annotated[int, Field(ge=1, le=250, description="MAVLink system id of its vehicle")] | None
    ) = Field(
        default=None, description="MAVLink system id of its vehicle, 1..250 (default: assigned "
        "when flying)")
    network: Annotated[
        int, Field(ge=0, le=MAX_DRONES, description="MAVLink network index (>250 drones)")
    ] = 0
    start: Row | None = Field(default=None, description="start position, show frame ENU m")


class GraphModel(_Model):
    """The communication graph. Edge ``[i, j]``: drone i receives from drone j (1-based)."""

    kind: Literal["explicit", "directed-ring", "ring", "complete", "knn"] = Field(
        default="knn",
        description="explicit (edges), directed-ring, ring, complete, or knn (each drone "
        "hears its k nearest in the first formation)")
    edges: list[list[int]] | None = Field(
        default=None, description="explicit: [i, j] pairs, drone i receives from drone j (1-based)")
    k: Annotated[int, Field(ge=1, description="neighbours per drone (knn)")] = 6


class AvoidanceModel(_Model):
    """Artificial-potential-field avoidance, switched on inside distance ``d`` (m)."""

    enabled: bool = Field(default=True, description="avoidance on (true) or off")
    b: Annotated[float, Field(gt=0, description="repulsion scale, m^2/s^2")] = 10.0
    rho_min: Annotated[float, Field(gt=0, description="minimum allowed distance, m")] = 1.0
    d: Annotated[float, Field(gt=0, description="avoidance switching distance, m")] = 3.0
    delta: Annotated[float, Field(ge=0, description="tangential gain, 1/s")] = 1.0
    method: Annotated[
        Literal["apf", "barrier"],
        Field(description="apf: the seed paper's law alone; barrier: the law's command through "
              "the safety filter that keeps every pair >= keep_m apart under the acceleration "
              "limits, lag_s and latency_s"),
    ] = "apf"
    keep_m: (
        Annotated[float, Field(gt=0, description="distance the barrier keeps between every "
                               "pair, m (default rho_min; at least rho_min; e.g. "
                               "safety.min_distance_m to hold that)")]
        | None
    ) = Field(default=None, description="distance the barrier keeps between every pair, m (default "
              "rho_min; at least rho_min; e.g. safety.min_distance_m to hold that)")
    lag_s: Annotated[float, Field(ge=0, description="velocity-loop lag (first-order time "
                                  "constant) the barrier assumes and simulate flies with "
                                  "method: barrier, s")] = 0.5
    latency_s: Annotated[float, Field(ge=0, description="loop latency (telemetry age + link + "
                                      "autopilot) the barrier assumes and simulate flies with "
                                      "method: barrier, s")] = 0.1
    margin_m: Annotated[float, Field(ge=0, description="extra distance the barrier adds to "
                                     "keep_m for model error, m")] = 0.0


class AnchoringModel(_Model):
    """Virtual-leader pinning to the show's absolute reference (beyond the paper)."""

    enabled: bool = Field(
        default=True, description="pin drones to the absolute reference (true) or "
        "fly the paper's consensus only")
    k_p: Annotated[float, Field(gt=0, description="pinning gain (weight of the leader edge)")] = 1.0
    pinned: Literal["all"] | list[int] = Field(
        default="all", description="all, or the 1-based numbers of the pinned drones")


class ControllerModel(_Model):
    """Consensus gains and the avoidance / anchoring blocks."""

    gains: Literal["manual", "auto"] | None = Field(
        default=None, description="auto: design k1, k2 from the graph; manual: k1, k2 as written "
        "(default: manual when k1/k2 are given)")
    k1: Annotated[float, Field(gt=0, description="position gain, 1/s^2")] | None = Field(
        default=None, description="position gain, 1/s^2")
    k2: Annotated[float, Field(gt=0, description="velocity gain, 1/s")] | None = Field(
        default=None, description="velocity gain, 1/s")
    k3: (
        Annotated[float, Field(gt=0, description="integral gain, 1/s^3 (off when absent)")] | None
    ) = Field(default=None, description="integral gain, 1/s^3 (off when absent)")
    avoidance: AvoidanceModel = Field(
        default_factory=AvoidanceModel, description="collision avoidance of the control law")
    anchoring: AnchoringModel = Field(
        default_factory=AnchoringModel, description="pinning to the show's absolute positions")


_LIMITS = ("VEHICLE LIMIT: what the controller may command (it saturates to it); preflight's "
           "threshold is safety.allowed_{}; t: auto plans within the lower of the two")
_SAFETY = ("PREFLIGHT THRESHOLD: what preflight allows (a finding above it); the controller's "
           "saturation is limits.max_{}; t: auto plans within the lower of the two")


class LimitsModel(_Model):
    """VEHICLE LIMITS the controller saturates to (m/s, m/s^2): what it may command.

    Not the ``safety.allowed_*`` thresholds of preflight (named apart on purpose); ``t: auto``
    plans within the lower of the two (:func:`showctl.show.limits.effective_limits`).
    """

    max_speed_m_s: PosFloat = Field(default=8.0, description="speed (3D), m/s. " + _LIMITS.format(
        "horizontal_speed_m_s and safety.allowed_vertical_speed_m_s"))
    max_accel_m_s2: PosFloat = Field(default=4.0, description="acceleration (3D), m/s^2. " +
                                     _LIMITS.format("accel_m_s2"))
    max_horizontal_speed_m_s: PosFloat | None = Field(
        default=None, description="horizontal speed, m/s (default max_speed_m_s). " +
        _LIMITS.format("horizontal_speed_m_s"))
    max_vertical_speed_m_s: PosFloat | None = Field(
        default=None, description="vertical speed, m/s (default max_speed_m_s). " +
        _LIMITS.format("vertical_speed_m_s"))
    max_horizontal_accel_m_s2: PosFloat | None = Field(
        default=None, description="horizontal acceleration, m/s^2 (default max_accel_m_s2). " +
        _LIMITS.format("accel_m_s2"))
    max_vertical_accel_m_s2: PosFloat | None = Field(
        default=None, description="vertical acceleration, m/s^2 (default max_accel_m_s2). " +
        _LIMITS.format("accel_m_s2"))


class ShapeModel(_Model):
    """A formation generated for every drone (show frame, m): parametric or from content."""

    kind: Literal["circle", "grid", "line", "sphere", "text", "svg", "image", "points"] = Field(
        description="circle, grid, line, sphere: parametric; text: a string's glyph outlines; "
        "svg: an SVG file's paths; image: a PNG's bright pixels; points: a CSV of x, y, z"
    )
    center: Row = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="centre of the shape (content: of its bounding box), show frame ENU m",
    )
    radius_m: PosFloat | None = Field(default=None, description="circle and sphere radius, m")
    phase_deg: float = Field(
        default=0.0, description="circle: angle of drone 1 from the plane's first "
        "axis, counter-clockwise, deg")
    spacing_m: PosFloat | None = Field(default=None, description="grid and line spacing, m")
    columns: Annotated[int, Field(ge=1)] | None = Field(
        default=None, description="grid: drones per row (default ceil(sqrt(N))), count")
    plane: Literal["xy", "xz", "yz"] = Field(
        default="xy",
        description="show frame plane of a planar shape (content: right, up = its first, "
        "second axis; xz faces an audience on the -y side)")
    text: str | None = Field(default=None, description="text: the string to draw")
    font: str | None = Field(default=None, description="text: a font family (default DejaVu Sans, "
                             "shipped with matplotlib) or a .ttf/.otf file relative to the show")
    weight: Literal["normal", "bold"] = Field(default="normal", description="text: font weight")
    file: str | None = Field(default=None, description="svg, image (PNG), points (CSV): the file, "
                             "relative to the show file")
    height_m: PosFloat | None = Field(
        default=None,
        description="text: cap height (the height of 'H'), m; svg, image: the content's "
        "height, m; points: optional, scales the CSV's y extent to this height, m")
    threshold: Annotated[int, Field(ge=0, le=255)] = Field(
        default=128, description="image: a pixel is lit when its brightest channel (0..255) is at "
        "least this")


class SinusoidModel(_Model):
    """A sinusoid added to the offsets: ``A * sin(2 pi (t - t_start) / period + phase)``."""

    kind: Literal["sinusoid"] = Field(default="sinusoid", description="the motion: sinusoid")
    amplitude_m: Row | Rows = Field(description="amplitude [x, y(, z)] for all drones or one "
                                    "row per drone, show frame ENU m")
    period_s: PosFloat = Field(description="period, s")
    phase_deg: float | list[float] = Field(default=0.0, description="phase, deg, or one per drone")
    t_start_s: NonNegFloat = Field(default=0.0, description="start of the motion, s")
    t_end_s: NonNegFloat | None = Field(default=None, description="end of the motion, s (default "
                                        "duration_s)")
    ramp_s: NonNegFloat = Field(
        default=0.0, description="minimum-jerk fade in and out at each end, s "
        "(0: abrupt)")


class KeyframeModel(_Model):
    """Formation offsets h_i reached at time ``t`` (s), held for ``hold_s`` before moving on."""

    t: NonNegFloat | Literal["auto"] = Field(
        description="time the formation is reached, s; auto: the earliest arrival that the "
        "limits (min of safety.* and limits.*) and safety.min_distance_m allow, from the "
        "previous keyframe's end of hold (the first keyframe: 0)"
    )
    offsets: Rows | None = Field(
        default=None, description="one [x, y(, z)] row per drone, show frame "
        "ENU m")
    shape: ShapeModel | None = Field(default=None, description="a generated formation instead of "
                                     "offsets")
    hold_s: NonNegFloat = Field(default=0.0, description="how long the formation is held after t "
                                "before the next move starts, s")
    pass_margin_m: NonNegFloat = Field(
        default=0.0, description="t: auto: extra distance kept where two drones pass each other "
        "in the middle of this transition, beyond safety.min_distance_m, m (room for the flown "
        "vehicles' tracking error; formations keep their own spacing)")
    _t_number_or_auto = field_validator("t", mode="before")(_number_or_auto)
    assign: Literal["auto", "none"] = Field(
        default="none",
        description="auto: the drones take this formation's slots in the order that minimises "
        "the sum of squared flight distances from the previous keyframe (the first: from the "
        "start positions), so the straight paths do not cross; none: drone i takes row i",
    )


class GradientModel(_Model):
    """Colours along a show frame axis: ``low`` at the drone lowest on it, ``high`` at the
    highest, linear in between (positions of the formation at the key's time)."""

    axis: Literal["x", "y", "z"] = Field(description="show frame axis (ENU) of the gradient")
    low: list[int] = Field(description="[r, g, b] 0..255 at the lowest coordinate")
    high: list[int] = Field(description="[r, g, b] 0..255 at the highest coordinate")


class BlinkModel(_Model):
    """Blinking from this key until the next: on for ``on_s`` at the start of every period."""

    period_s: PosFloat = Field(description="blink period, s")
    on_s: PosFloat = Field(description="time lit in each period (the rest is black), s")


class LightKeyModel(_Model):
    """A colour reached at ``t`` (s): one RGB (0..255) for all drones, one row per drone,
    ``content`` (the colours of a content formation), or a gradient; optionally blinking."""

    t: NonNegFloat = Field(description="time the colour is reached, s (after the formation's "
                           "arrival when 'formation' is given)")
    formation: Annotated[int, Field(ge=0)] | None = Field(
        default=None,
        description="index in formations (0-based, as in formations[2]): t counts from "
        "the time that formation is reached (for t: auto shows)")
    rgb: list[int] | list[list[int]] | Literal["content"] | None = Field(
        default=None, description="[r, g, b] 0..255 for all drones, one row per drone, or content: "
        "the colours of the svg, image or points formation named by 'formation'")
    gradient: GradientModel | None = Field(
        default=None, description="colours along an axis instead "
        "of rgb")
    fade_s: NonNegFloat = Field(
        default=0.0, description="linear fade from the previous colour over "
        "the fade_s before t, s (0: a step)")
    blink: BlinkModel | None = Field(default=None, description="blink from t until the next key")


class OriginModel(_Model):
    """Geodetic anchor of the show frame (WGS-84 degrees, m AMSL, heading clockwise from north)."""

    lat: Annotated[float, Field(ge=-90, le=90, description="latitude, deg (WGS-84)")]
    lon: Annotated[float, Field(ge=-180, le=180, description="longitude, deg (WGS-84)")]
    alt_m: float = Field(
        default=0.0, description="altitude of the show origin (the ground), m AMSL")
    heading_deg: float = Field(
        default=0.0, description="direction of the show frame's +y axis, deg "
        "clockwise from north (0: x east, y north)")


class GeofenceModel(_Model):
    """A polygon (show frame x/y m, or lat/lon degrees) with a ceiling (m) and a margin (m)."""

    polygon: Rows | None = Field(default=None, description="vertices [x, y], show frame m")
    polygon_latlon: Rows | None = Field(default=None, description="vertices [lat, lon], deg (needs "
                                        "origin)")
    ceiling_m: PosFloat | None = Field(
        default=None, description="ceiling, m above the ground (flown "
        "heights: offsets + altitude_m)")
    margin_m: NonNegFloat = Field(
        default=2.0, description="distance kept inside the fence and below "
        "the ceiling, m")


class LinkLossModel(_Model):
    """The vehicles' own link-loss failsafe, set by fly before arming."""

    action: Literal["land", "rtl"] = Field(
        default="rtl", description="when the ground station is lost: rtl (the default), the "
        "layered return: each drone climbs straight up to its own designed height, flies home "
        "at it, waits over home and lands on its takeoff spot, which keeps stacked drones apart; "
        "or land where it is (each drone in its own column: stacked drones come down onto each "
        "other)")
    timeout_s: Annotated[float, Field(ge=0.1, le=30)] = Field(
        default=1.0, description="seconds without setpoints before the vehicle acts, s")
    rtl_base_m: PosFloat = Field(default=15.0, description="rtl: return height of the lowest "
                                 "vehicle above its home, m")
    rtl_step_m: PosFloat = Field(default=3.0, description="rtl: height between two vehicles' "
                                 "return layers, m")


class SafetyModel(_Model):
    """PREFLIGHT THRESHOLDS (defaults: Skybrush Studio's): what preflight allows.

    Not the vehicle ``limits.max_*`` the controller saturates to: the speed and acceleration
    thresholds are ``allowed_*`` so that the two cannot be mistaken for each other (the keys
    ``safety.max_*_speed_m_s`` and ``safety.max_accel_m_s2`` of earlier versions are refused with
    their new names).
    """

    min_distance_m: PosFloat = Field(
        default=3.0, description="PREFLIGHT THRESHOLD: closest two drones "
        "may come, m; t: auto and content shapes keep it too")
    max_altitude_m: PosFloat = Field(
        default=150.0, description="PREFLIGHT THRESHOLD: highest flown "
        "height, m above the ground")
    allowed_horizontal_speed_m_s: PosFloat = Field(
        default=8.0, description="horizontal speed, m/s. " + _SAFETY.format("horizontal_speed_m_s"))
    allowed_vertical_speed_m_s: PosFloat = Field(
        default=2.0, description="vertical speed, m/s (also the "
        "takeoff climb and landing descent). " + _SAFETY.format("vertical_speed_m_s"))
    allowed_accel_m_s2: PosFloat = Field(default=4.0, description="acceleration (3D), m/s^2. " +
                                         _SAFETY.format("accel_m_s2"))
    min_nav_altitude_m: NonNegFloat = Field(default=2.5, description="PREFLIGHT THRESHOLD: lowest "
                                            "height of a drone moving sideways, m")
    geofence: GeofenceModel | None = Field(
        default=None, description="PREFLIGHT THRESHOLD and flight "
        "fence: polygon, ceiling, margin")
    geofence_action: Literal["land-vehicle", "land-all"] = Field(
        default="land-vehicle",
        description="when a drone leaves the fence in flight: land it, or all")
    battery_flight_time_s: PosFloat = Field(default=900.0, description="flight time of a full "
                                            "battery, s")
    min_battery_pct: Annotated[float, Field(ge=0, le=100)] = Field(
        default=30.0, description="PREFLIGHT THRESHOLD: battery left at landing, percent")
    slot_tolerance_m: PosFloat = Field(
        default=2.0, description="PREFLIGHT THRESHOLD (live): largest "
        "distance of a vehicle from its ground slot, m")
    formation_tolerance_m: PosFloat = Field(default=0.5, description="PREFLIGHT THRESHOLD: largest "
                                            "simulated formation error at a keyframe, m")
    vehicle_radius_m: NonNegFloat = Field(default=0.25, description="radius of a vehicle, m")
    landing: Literal["land", "rtl"] = Field(default="land", description="land where the show ends "
                                            "(vertically below the last keyframe) or rtl")
    link_loss: LinkLossModel = Field(
        default_factory=LinkLossModel, description="what each vehicle does by itself when the "
        "ground station is lost (set by fly before arming, forecast by preflight)")


class ShowFile(_Model):
    """A showctl show file, version 1."""

    version: Literal[1] = Field(description="show file version: 1")
    name: str = Field(default="untitled", description="the show's name")
    drones: Annotated[int, Field(ge=1, le=MAX_DRONES)] | list[DroneEntry] = Field(
        description="the drone count, or a list of {id, sysid, network, start}")
    initial: Rows | None = Field(
        default=None, description="start positions, one [x, y(, z)] per drone, "
        "show frame ENU m (default: the first formation at z = 0, the "
        "ground slots)")
    graph: GraphModel = Field(
        default_factory=GraphModel, description="the communication graph")
    controller: ControllerModel = Field(
        default_factory=ControllerModel, description="the control law's gains and options")
    limits: LimitsModel = Field(
        default_factory=LimitsModel,
        description="VEHICLE LIMITS the controller saturates to (not "
        "preflight's safety thresholds)")
    formations: Annotated[list[KeyframeModel], Field(min_length=1)] = Field(
        description="keyframes: offsets h_i reached at t, show frame ENU m (z = 0 of the first "
        "is the ground; altitude_m lifts the show)")
    motions: list[SinusoidModel] = Field(default_factory=list,
                                         description="sinusoids added to the offsets")
    lights: list[LightKeyModel] | None = Field(default=None, description="LED colour keys")
    duration_s: PosFloat | Literal["auto"] = Field(
        description="show length, s; auto: the end of the last keyframe's hold"
    )
    altitude_m: NonNegFloat = Field(default=0.0, description="height added to the whole show when "
                                    "flying, m (the takeoff climbs to it; simulate ignores it)")
    origin: OriginModel | None = Field(default=None, description="where the show frame is on Earth "
                                       "(needed by fly)")
    safety: SafetyModel = Field(
        default_factory=SafetyModel,
        description="PREFLIGHT THRESHOLDS (not the vehicle limits the "
        "controller saturates to)")

    _duration_number_or_auto = field_validator("duration_s", mode="before")(_number_or_auto)

    @field_validator("version", mode="before")
    @classmethod
    def _version_is_int(cls, v: Any) -> Any:
        # Literal[1] alone accepts true and 1.0 (they compare equal to 1)
        if type(v) is not int:
            raise PydanticCustomError(
                "literal_error", "Input should be 1", {"expected": "1 (an integer)"}
            )
        return v

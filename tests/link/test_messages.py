"""Byte round-trips of the pure builders through pymavlink's MAVLink object (no socket)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.link import messages as m


def _roundtrip(msg):
    packer = mav.MAVLink(None, srcSystem=m.GCS_SYSID, srcComponent=m.GCS_COMPID)
    data = msg.pack(packer)
    parser = mav.MAVLink(None)
    out = parser.parse_buffer(data)
    assert out is not None and len(out) == 1
    return out[0]


def test_type_masks_match_design():
    assert m.TYPE_MASK_VELOCITY == 3527
    assert m.TYPE_MASK_VELOCITY_ACCEL == 3079
    assert m.TYPE_MASK_ACCEL == 3135
    assert m.TYPE_MASK_POS_VEL_ACCEL == 3072


@pytest.mark.parametrize("kind", ["velocity", "acceleration", "velocity+accel"])
def test_show_setpoint_roundtrip_converts_enu_to_ned(kind):
    vel_show = np.array([1.0, 2.0, 3.0])  # east, north, up
    acc_show = np.array([0.5, -0.25, -1.0])
    got = _roundtrip(m.show_setpoint(7, vel_show, acc_show, heading_deg=0.0, kind=kind))
    assert got.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert got.target_system == 7 and got.target_component == 1
    assert got.coordinate_frame == mav.MAV_FRAME_LOCAL_NED
    assert got.type_mask == m.SETPOINT_KINDS[kind]
    assert (got.vx, got.vy, got.vz) == pytest.approx((2.0, 1.0, -3.0))
    assert (got.afx, got.afy, got.afz) == pytest.approx((-0.25, 0.5, 1.0))


def test_show_setpoint_rotates_with_heading():
    # heading 90: the show's +y axis points east, so +y show velocity is +east = NED y.
    got = _roundtrip(m.show_setpoint(1, np.array([0.0, 1.0, 0.0]), np.zeros(3), 90.0))
    assert (got.vx, got.vy, got.vz) == pytest.approx((0.0, 1.0, 0.0), abs=1e-6)


def test_commands_roundtrip():
    got = _roundtrip(m.arm(3, confirmation=2))
    assert (got.command, got.param1, got.confirmation) == (400, 1.0, 2)
    got = _roundtrip(m.set_mode(3, 6))
    assert (got.command, got.param1, got.param2, got.param3) == (176, 1.0, 6.0, 0.0)
    got = _roundtrip(m.takeoff(3, 5.0))
    assert (got.command, got.param7) == (22, 5.0)
    got = _roundtrip(m.land(3))
    assert got.command == 21 and math.isnan(got.param4) and math.isnan(got.param7)
    got = _roundtrip(m.set_message_interval(3, 32, 20.0))
    assert (got.command, got.param1, got.param2) == (511, 32.0, 50000.0)
    got = _roundtrip(m.set_message_interval(3, 30, 0))
    assert got.param2 == -1.0
    got = _roundtrip(m.request_message(3, mav.MAVLINK_MSG_ID_HOME_POSITION))
    assert (got.command, got.param1) == (512, 242.0)


def test_led_control_matches_trace_layout():
    got = _roundtrip(m.led_control(1, (255, 0, 128)))
    assert (got.instance, got.pattern, got.custom_len) == (42, 42, 3)
    assert list(got.custom_bytes[:3]) == [255, 0, 128]


def test_signed_roundtrip_and_wrong_key_rejected():
    key = bytes(range(32))
    packer = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    packer.signing.secret_key = key
    packer.signing.sign_outgoing = True
    packer.signing.timestamp = 1
    data = m.arm(1).pack(packer)
    good = mav.MAVLink(None)
    good.signing.secret_key = key
    assert good.parse_buffer(data)[0].command == 400
    bad = mav.MAVLink(None)
    bad.signing.secret_key = bytes(32)
    with pytest.raises(mav.MAVError, match="signature"):
        bad.parse_buffer(data)


def test_words_for_results_and_commands():
    assert m.result_text(mav.MAV_RESULT_UNSUPPORTED) == "unsupported"
    assert m.command_name(400) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert m.command_name(31999) == "command 31999"

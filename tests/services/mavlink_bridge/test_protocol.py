"""The bridge's mirrored MAVLink numbers equal pymavlink's."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from services.mavlink_bridge import protocol as p


def test_the_mirrored_constants_are_pymavlinks() -> None:
    names = [
        "MAV_TYPE_GROUND_ROVER",
        "MAV_TYPE_ONBOARD_CONTROLLER",
        "MAV_TYPE_GCS",
        "MAV_AUTOPILOT_ARDUPILOTMEGA",
        "MAV_AUTOPILOT_INVALID",
        "MAV_COMP_ID_ONBOARD_COMPUTER",
        "MAV_COMP_ID_AUTOPILOT1",
        "MAV_STATE_UNINIT",
        "MAV_STATE_BOOT",
        "MAV_STATE_CALIBRATING",
        "MAV_STATE_ACTIVE",
        "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
        "MAV_MODE_FLAG_SAFETY_ARMED",
        "MAV_FRAME_LOCAL_NED",
        "MAV_FRAME_LOCAL_OFFSET_NED",
        "MAV_FRAME_BODY_NED",
        "MAV_FRAME_BODY_OFFSET_NED",
        "MAV_CMD_DO_SET_MODE",
        "MAV_CMD_COMPONENT_ARM_DISARM",
        "MAV_CMD_SET_MESSAGE_INTERVAL",
        "MAV_CMD_REQUEST_MESSAGE",
        "MAV_RESULT_ACCEPTED",
        "MAV_RESULT_TEMPORARILY_REJECTED",
        "MAV_RESULT_DENIED",
        "MAV_RESULT_UNSUPPORTED",
        "MAV_RESULT_FAILED",
    ]
    for name in names:
        assert getattr(p, name) == getattr(mav, name), name
    for short in (
        "X",
        "Y",
        "Z",
        "VX",
        "VY",
        "VZ",
        "AX",
        "AY",
        "AZ",
        "FORCE_SET",
        "YAW",
        "YAW_RATE",
    ):
        suffix = "" if short == "FORCE_SET" else "_IGNORE"
        ours = getattr(p, f"TYPEMASK_{short}{suffix}")
        assert ours == getattr(mav, f"POSITION_TARGET_TYPEMASK_{short}{suffix}"), short
    ids = {
        "MSG_HEARTBEAT": "HEARTBEAT",
        "MSG_SYS_STATUS": "SYS_STATUS",
        "MSG_GPS_RAW_INT": "GPS_RAW_INT",
        "MSG_ATTITUDE": "ATTITUDE",
        "MSG_LOCAL_POSITION_NED": "LOCAL_POSITION_NED",
        "MSG_GLOBAL_POSITION_INT": "GLOBAL_POSITION_INT",
        "MSG_GPS_GLOBAL_ORIGIN": "GPS_GLOBAL_ORIGIN",
    }
    for ours, theirs in ids.items():
        assert getattr(p, ours) == getattr(mav, f"MAVLINK_MSG_ID_{theirs}"), ours


def test_the_velocity_type_mask_is_1511() -> None:
    assert p.TYPE_MASK_VELOCITY_YAW_RATE == 1511
    assert not p.TYPE_MASK_VELOCITY_YAW_RATE & (p.TYPEMASK_VX_IGNORE | p.TYPEMASK_VY_IGNORE)
    assert not p.TYPE_MASK_VELOCITY_YAW_RATE & p.TYPEMASK_YAW_RATE_IGNORE


def test_rovers_modes_are_pymavlinks() -> None:
    theirs = {
        getattr(mav, n): n.removeprefix("ROVER_MODE_")
        for n in dir(mav)
        if n.startswith("ROVER_MODE_") and n != "ROVER_MODE_ENUM_END"
    }
    theirs[16] = "INITIALISING"  # pymavlink spells it INITIALIZING; ArduPilot's GCSs say this
    assert theirs == p.ROVER_MODES
    assert (p.ROVER_MODE_MANUAL, p.ROVER_MODE_HOLD, p.ROVER_MODE_GUIDED) == (0, 4, 15)
    assert p.ROVER_MODE_INITIALISING == mav.ROVER_MODE_INITIALIZING
    assert p.mode_name(15) == "GUIDED"
    assert p.mode_name(99) == "MODE(99)"

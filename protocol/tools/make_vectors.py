"""Write the shared test vectors protocol/vectors/*.json with pymavlink (run: make protocol-vectors).

Each file holds one message: its field values (float fields are exact float32 values), the exact MAVLink 2 bytes
unsigned and signed (fixed seq, sysid, compid, link id, timestamp and key), and the CAN FD frames the signed
packet becomes. The C test (firmware/tests/test_vectors.c, through build/generated/c/cs_vectors.h) and the
pytest (tests/protocol/test_vectors.py) check both encoders and decoders against these files.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from pathlib import Path

from pymavlink.dialects.v20 import clusterspace as mav_dialect

from station.link.canfd import CAN_EFF_FLAG, Segmenter

# The key is a published test key, never used by an installation (those come from station.link.keygen).
TEST_KEY = bytes(range(0x40, 0x60))
LINK_ID = 3
TIMESTAMP_10US = 0x0123456789AB


def f32(value: float) -> float:
    """The float32 value nearest to value, as a Python float (exact in JSON)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


# name, sysid, compid, seq, CAN priority, fields
CASES: list[tuple[str, int, int, int, int, dict]] = [
    ("CS_ROBOT_STATE", 2, 1, 17, 4, {
        "x_m": f32(1.25), "y_m": f32(-2.5), "heading_cdeg": -17999, "status": 0b10110, "cmd_seq": 4242}),
    # Twelve robots (mask 0xFFF) with both extremes of the fixed point; robot 12 moves only east, so the trailing
    # zero of its north element is trimmed from the wire (C and pymavlink must trim alike).
    ("CS_VELOCITY_BROADCAST", 255, 190, 200, 2, {
        "station_time_us": 987654321012, "robot_mask": 0xFFF, "seq": 65535,
        "velocity_mmps": [100, -200, 300, 400, -500, 600, 32767, -32768, 0, 1, -1, 0, 250, 250, -250, -250, 7, 8,
                          -9, 10, 11, -12, 1234, 0] + [0] * 40}),
    ("CS_OBSTACLE", 255, 190, 1, 4, {
        "station_time_us": 5000000, "x_m": f32(4.0), "y_m": f32(-1.5), "influence_radius_m": f32(1.2),
        "collision_radius_m": f32(0.4), "nu": f32(1.0), "xi": f32(0.5), "age_ms": 250, "obstacle_id": 7,
        "index": 1, "count": 3}),
    ("CS_HIL_SENSORS", 250, 1, 99, 1, {
        "sim_time_us": 20000, "encoder_left_counts": -123456, "encoder_right_counts": 2147483000,
        "gyro_z_radps": f32(0.0625), "compass_heading_rad": f32(-3.0), "uwb_x_m": f32(10.5),
        "uwb_y_m": f32(-7.25), "uwb_valid": 1, "radio_rx_bytes_total": 4000000123, "can_rx_frames_total": 77}),
    ("CS_HIL_ACTUATORS", 1, 1, 0, 1, {
        "sim_time_us": 20000, "left_duty": f32(-0.75), "right_duty": f32(1.0), "status": 16,
        "radio_tx_bytes_total": 123456, "can_tx_frames_total": 4294967295}),
    ("CS_TARGET_FIX", 250, 1, 42, 4, {
        "time_us": 61000000, "x_m": f32(-3.125), "y_m": f32(8.5), "valid": 1, "quality": 87}),
    ("CS_LINK_STATUS", 3, 1, 250, 4, {
        "time_us": 4000000007, "session_time_us": 98765432101, "boot_nonce": 0xC0FFEE01, "rx_crc_errors": 1,
        "rx_unsigned": 2, "rx_bad_signature": 3, "rx_replayed": 4, "rx_stale": 5, "rx_old_session": 6,
        "rx_unknown_msgid": 7, "rx_bad_flags": 8, "rx_bad_length": 9, "rx_can_gaps": 10, "rx_streams_full": 11,
        "fixes_rejected": 4294967295, "cpu_load": 373}),
    ("CS_SESSION_OPEN", 255, 190, 12, 2, {
        "station_time_us": 98765432101, "boot_nonce": 0xC0FFEE01, "target_system": 3, "arm": 1}),
    ("HEARTBEAT", 1, 1, 5, 6, {
        "type": 10, "autopilot": 8, "base_mode": 128, "custom_mode": 0, "system_status": 4, "mavlink_version": 3}),
    ("PARAM_SET", 255, 190, 9, 6, {
        "target_system": 1, "target_component": 1, "param_id": "VEL_KP", "param_value": f32(1.5),
        "param_type": 9}),
    ("PARAM_VALUE", 1, 1, 10, 6, {
        "param_id": "AVOID_K", "param_value": f32(0.25), "param_type": 9, "param_count": 12, "param_index": 4}),
    ("COMMAND_LONG", 255, 190, 11, 2, {
        "target_system": 2, "target_component": 1, "command": 400, "confirmation": 0, "param1": 1.0,
        "param2": 0.0, "param3": 0.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}),
]


def field_types(msg_class) -> dict[str, str]:
    # fieldtypes follow fieldnames; array_lengths follow the wire order (ordered_fieldnames)
    lengths = dict(zip(msg_class.ordered_fieldnames, msg_class.array_lengths, strict=True))
    types = {}
    for name, ftype in zip(msg_class.fieldnames, msg_class.fieldtypes, strict=True):
        types[name] = f"{ftype}[{lengths[name]}]" if lengths[name] else ftype
    return types


def build(name: str, sysid: int, compid: int, seq: int, priority: int, fields: dict) -> dict:
    msg_class = mav_dialect.mavlink_map[getattr(mav_dialect, f"MAVLINK_MSG_ID_{name}")]
    values = [fields[n].encode() if isinstance(fields[n], str) else fields[n] for n in msg_class.fieldnames]

    plain = mav_dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    plain.seq = seq
    unsigned = bytes(msg_class(*values).pack(plain))

    signer = mav_dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    signer.seq = seq
    signer.signing.secret_key = TEST_KEY
    signer.signing.link_id = LINK_ID
    signer.signing.timestamp = TIMESTAMP_10US
    signer.signing.sign_outgoing = True
    signed = bytes(msg_class(*values).pack(signer))

    frames = Segmenter(node_id=sysid, first_seq=seq).segment(signed, priority)
    return {
        "message": name,
        "msgid": msg_class.id,
        "fields": fields,
        "field_types": field_types(msg_class),
        "header": {"seq": seq, "sysid": sysid, "compid": compid},
        "signing": {"key_hex": TEST_KEY.hex(), "link_id": LINK_ID, "timestamp_10us": TIMESTAMP_10US},
        "unsigned_hex": unsigned.hex(),
        "signed_hex": signed.hex(),
        "can": {
            "node_id": sysid,
            "priority": priority,
            "first_seq": seq,
            "frames": [
                {"can_id": f"0x{f.arbitration_id | CAN_EFF_FLAG:08x}", "len": len(f.data), "flags": f.flags,
                 "data_hex": f.data.hex()}
                for f in frames
            ],
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="protocol/vectors", help="directory for the JSON files")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for case in CASES:
        vector = build(*case)
        path = out / f"{case[0].lower()}.json"
        path.write_text(json.dumps(vector, indent=1) + "\n")
        print(f"vectors: wrote {path} ({len(vector['signed_hex']) // 2} bytes signed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

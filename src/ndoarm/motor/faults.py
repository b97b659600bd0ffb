"""Motor fault codes as data, per reply variant, with their source (like openarm_can's
``motor_error_to_string``): the reply's error field as names for status, the FAULT reason and the log.
Pure."""

from __future__ import annotations

# code -> name, per reply variant; the source of each table
FAULT_NAMES: dict[str, dict[int, str]] = {
    # CubeMars AK, MIT mode, V1/V2 firmware: byte 7 of the reply (TMotorCANControl MIT_Params
    # ERROR_CODES; shared/research/anchors.md [T1])
    "cubemars8": {
        1: "over-temperature",
        2: "over-current",
        3: "over-voltage",
        4: "under-voltage",
        5: "encoder fault",
        6: "phase current imbalance",
    },
    # Damiao DM-J43xx: the high nibble of byte 0 (0 disabled, 1 enabled, 8 and up faults; Damiao's
    # manual and damiao-motor; anchors.md [D1, D2])
    "damiao8": {
        0x8: "over-voltage",
        0x9: "under-voltage",
        0xA: "over-current",
        0xB: "MOS over-temperature",
        0xC: "coil over-temperature",
        0xD: "communication loss",
        0xE: "overload",
    },
    "katz6": {},  # Ben Katz's firmware reports no error field
}
FAULT_SOURCES = {
    "cubemars8": "CubeMars AK MIT-mode reply byte 7 (TMotorCANControl ERROR_CODES)",
    "damiao8": "Damiao DM-J43xx reply byte 0 high nibble (Damiao manual, damiao-motor)",
    "katz6": "none in the frame",
}


def fault_name(variant: str, code: int) -> str:
    """The name of a motor's fault code ("unknown fault 0x..." for a code the table does not know)."""
    if not code:
        return "none"
    return FAULT_NAMES.get(variant, {}).get(code, f"unknown fault {code:#x}")

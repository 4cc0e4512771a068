#!/usr/bin/env python3
"""Regenerates the reference values of scenarios/uavbs/MODEL.md from the model's equations.

usage: scripts/uavbs_reference_values.py [--check]

An implementation of the uavbs physics of its own (plain Python, no marl code): the exit point
by the slab method (eq. 7), distances and angle (eqs. 8-10), floors crossed (eq. 11), the path
loss terms (eqs. 2-6), the link budget (eqs. 14-15), the data rates of Table III, the rotorcraft
powers (eqs. 18-19), the battery and the per-slot costs (eq. 20). It prints each reference line
as MODEL.md writes it; the C++ tests (tests/uavbs/test_uavbs_physics.cc) assert the same
values of the C++ code. With --check it exits 1 unless every line appears in MODEL.md, so the
page, this script and the tests cannot drift apart. Runs as the unit test
UavbsModel.ReferenceValuesRegenerateFromTheEquations.
"""
import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
MODEL = ROOT / "scenarios" / "uavbs" / "MODEL.md"

# The defaults (MODEL.md sections 1-4; Table IV and V of the paper).
BUILDING_M = (40.0, 40.0, 50.0)
FLOORS = 10
CARRIER_GHZ, G1, G2, G3 = 2.0, 14.0, 15.0, 0.5
USER_TX_DBM, NOISE_DBM, BANDWIDTH_MHZ = 20.0, -120.0, 20.0
DELTA, RHO, SOLIDITY, DISC_M2, OMEGA, RADIUS_M = 0.012, 1.225, 0.05, 0.503, 300.0, 0.4
TIP_MPS, D0, INDUCED_MPS, K, MASS_KG, GRAVITY = 120.0, 0.6, 4.03, 0.1, 1.375, 9.80665
SPEED_MPS, GRID_STEP_M, SLOT_S = 20.0, 5.0, 30.0
BATTERY_MAH, BATTERY_V = 5870.0, 15.2


def exit_point(user, uav):
    """Where the segment user -> uav leaves the building box (slab method; ties: lower axis)."""
    best_t, best_axis, best_face = math.inf, -1, 0.0
    for axis in range(3):
        direction = uav[axis] - user[axis]
        if direction == 0:
            continue
        face = BUILDING_M[axis] if direction > 0 else 0.0
        t = (face - user[axis]) / direction
        if t < best_t:
            best_t, best_axis, best_face = t, axis, face
    point = [user[a] + best_t * (uav[a] - user[a]) for a in range(3)]
    point[best_axis] = best_face
    return point


def floor_index(z_m):
    height = BUILDING_M[2] / FLOORS
    index = math.floor(z_m / height)
    if (index + 1) * height - z_m <= 1e-9:  # within 1e-9 m below a floor's base: that floor
        index += 1
    return index


def path_loss(user, uav):
    p_int = exit_point(user, uav)
    d_out = math.dist(uav, p_int)
    d_in = math.dist(p_int, user)
    dz = abs(uav[2] - user[2])
    theta = math.asin(min(1.0, dz / (d_out + d_in))) if dz > 0 else 0.0
    n_floor = abs(floor_index(user[2]) - floor_index(p_int[2]))
    terms = {
        "PL_b": 20 * math.log10(CARRIER_GHZ * (d_out + d_in)) + 32.4,
        "PL_wall": G1 + G2 * (1 - math.cos(theta)) ** 2,
        "PL_in": G3 * d_in,
        "PL_floor": n_floor * (G1 + G2 * (1 - math.sin(theta)) ** 2),
    }
    terms["PL"] = sum(terms.values())
    return p_int, d_out, d_in, theta, n_floor, terms


def number(value):
    return f"{value:g}"


def point(values):
    return "(" + ", ".join(number(v) for v in values) + ")"


def channel_lines():
    lines = []
    for user, uav in [((20.0, 20.0, 1.0), (50.0, 20.0, 2.5)), ((20.0, 20.0, 16.0), (50.0, 20.0, 2.5))]:
        p_int, d_out, d_in, theta, n_floor, t = path_loss(user, uav)
        lines.append(f"| {point(user)} | {point(uav)} | {point(p_int)} | {d_out:.4f} | {d_in:.4f} | {theta:.6f} | "
                     f"{n_floor} | {t['PL_b']:.3f} | {t['PL_wall']:.3f} | {t['PL_in']:.3f} | {t['PL_floor']:.3f} | "
                     f"{t['PL']:.3f} |")
    first = path_loss((20.0, 20.0, 1.0), (50.0, 20.0, 2.5))[5]["PL"]
    lines.append(f"an SNR of {USER_TX_DBM - first - NOISE_DBM:.3f} dB")  # eq. 15 in dB
    return lines


# Table III: (MCS, lower SINR bound in dB, modulation, bits per symbol, code rate x 1024).
TABLE_III = [(0, -6.4, "QPSK", 2, 120), (1, -4.4, "QPSK", 2, 193), (2, -2.4, "QPSK", 2, 308),
             (3, -0.1, "QPSK", 2, 449), (4, 1.6, "QPSK", 2, 602), (5, 4.2, "16QAM", 4, 378),
             (6, 5.3, "16QAM", 4, 434), (7, 6.4, "16QAM", 4, 490), (8, 7.2, "16QAM", 4, 553),
             (9, 8.1, "16QAM", 4, 616), (10, 8.7, "16QAM", 4, 658), (11, 10.0, "64QAM", 6, 466),
             (12, 11.1, "64QAM", 6, 517), (13, 12.0, "64QAM", 6, 567), (14, 13.0, "64QAM", 6, 616),
             (15, 13.7, "64QAM", 6, 666), (16, 14.7, "64QAM", 6, 719), (17, 15.5, "64QAM", 6, 772),
             (18, 16.5, "64QAM", 6, 822), (19, 17.6, "64QAM", 6, 873)]


def mcs_lines():
    lines = []
    for i, (index, lower, modulation, bits, rate) in enumerate(TABLE_III):
        upper = f"{TABLE_III[i + 1][1]:.1f}" if i + 1 < len(TABLE_III) else "(no end)"
        efficiency = bits * rate / 1024
        lines.append(f"| {index} | {lower:.1f} | {upper} | {modulation} | {bits} | {rate}/1024 | {efficiency:.4f} | "
                     f"{efficiency * BANDWIDTH_MHZ:.3f} |")
    return lines


def energy_lines():
    weight_n = MASS_KG * GRAVITY
    p0 = DELTA / 8 * RHO * SOLIDITY * DISC_M2 * OMEGA ** 3 * RADIUS_M ** 3  # eq. 18
    pi = (1 + K) * weight_n ** 1.5 / math.sqrt(2 * RHO * DISC_M2)         # eq. 18
    hover_w = p0 + pi
    v = SPEED_MPS
    move_w = (p0 * (1 + 3 * v ** 2 / TIP_MPS ** 2)                          # eq. 19
              + pi * math.sqrt(math.sqrt(1 + v ** 4 / (4 * INDUCED_MPS ** 4)) - v ** 2 / (2 * INDUCED_MPS ** 2))
              + 0.5 * D0 * RHO * SOLIDITY * DISC_M2 * v ** 3)
    battery_j = BATTERY_MAH * BATTERY_V * 3.6
    hover_j, move_j = hover_w * SLOT_S, move_w * SLOT_S
    return [f"| `W` | {weight_n:.3f} N |", f"| `P0` | {p0:.3f} W |", f"| `Pi` | {pi:.3f} W |",
            f"| `P_h` | {hover_w:.3f} W |", f"| `P_p(20 m/s)` | {move_w:.3f} W |",
            f"`E0 = {battery_j:,.1f} J`", f"{hover_j:,.1f} J by default", f"{move_j:,.3f} J by",
            f"(`{GRID_STEP_M / SPEED_MPS:.2f} s` by default)".replace("`", ""),
            f"pays for {math.floor(battery_j / hover_j)} full slots of hovering, or {math.floor(battery_j / move_j)} of"]


def main():
    lines = channel_lines() + mcs_lines() + energy_lines()
    if "--check" not in sys.argv[1:]:
        print("\n".join(lines))
        return 0
    text = " ".join(MODEL.read_text().split())  # wrapped lines compare as one
    missing = [line for line in lines if " ".join(line.split()) not in text]
    for line in missing:
        print(f"uavbs_reference_values: not in {MODEL.relative_to(ROOT)}: {line}")
    if missing:
        return 1
    print(f"uavbs_reference_values: all {len(lines)} reference lines regenerate from the equations")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""indsim: an independent simulator of an electric metro passenger door.

It writes labelled stroke datasets in doorwatch's interchange format (manifest.csv, one
CSV per stroke, truth.csv, answers.csv, dataset.toml). It was written from the paper, its
NOTES.md and the format description only, without reading doorwatch's own simulator.
The physics is the same kind (a DC motor with armature inductance driving a lead-screw
door drive, J w' = Kt i - alpha w - beta sgn(w) - tau_extra); the engineering differs on
purpose: a 24 V motor behind a 1.5:1 toothed belt with the encoder on the motor shaft,
cascaded position/speed/current loops with anti-windup and a current limit, a
jerk-limited S-curve, a slow end creep, 12-bit ADCs and a 4000 count/rev encoder.

README.md beside this file documents the model, its parameters and the format.
Run ``python tools/indsim/indsim.py --help`` for the command line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

VERSION = "1.0"

# --------------------------------------------------------------------------------------
# The paper's Table 4 (normal, roller failure, drive-nut fault), spindle side.
# --------------------------------------------------------------------------------------
NAMES = ("J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o")
TABLE4 = {
    "normal": (0.00643, 0.0056, 1.272, 0.00785, 0.0038, 1.28),
    "roller": (0.00741, 0.0080, 1.681, 0.00771, 0.0067, 1.63),
    "nut": (0.00844, 0.0041, 1.370, 0.00443, 0.0039, 1.31),
}
# Fault/normal ratios r per parameter (same direction). A fault of severity s scales the
# healthy parameter p to p * (1 + s * (r - 1)).
RATIOS = {
    "roller": tuple(f / n for f, n in zip(TABLE4["roller"], TABLE4["normal"])),
    "nut": tuple(f / n for f, n in zip(TABLE4["nut"], TABLE4["normal"])),
    # Extra classes for unknown-fault tests (indsim's own choice, not from the paper):
    # a dry, badly lubricated spindle (viscous friction up, a little Coulomb friction up)
    "lubrication": (1.0, 2.0, 1.10, 1.0, 2.2, 1.12),
    # a leaf rubbing on an obstruction part of the way: no parameter change at all, only
    # a position-dependent friction band (an unmodelled effect)
    "obstruction": (1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    # a worn motor: bearing wear (viscous friction up) and brush wear (Coulomb friction
    # up), with a commutation torque ripple once per motor revolution; Kt unchanged
    "motor_wear": (1.0, 1.25, 1.08, 1.0, 1.25, 1.08),
}
CLASSES = ("normal",) + tuple(RATIOS)

# --------------------------------------------------------------------------------------
# Drive design (indsim's engineering). All torques are at the MOTOR shaft, which is the
# shaft the encoder is on and the shaft truth.csv refers to.
# --------------------------------------------------------------------------------------
GEAR = 1.5  # motor revolutions per spindle revolution (toothed belt 1.5:1)
LEAD = 0.05  # leaf travel per spindle revolution, m (left/right hand thread, bi-parting)
KAPPA = 2.0 * math.pi * GEAR / LEAD  # motor rad per m of leaf travel (188.5)
ENCODER_CPR = 4000  # 1000-line quadrature encoder on the motor shaft
ENC_Q = 2.0 * math.pi / ENCODER_CPR

# Motor: 24 V permanent-magnet brushed DC motor.
KT_NOM = 0.165  # torque constant = back-EMF constant, N m/A = V s/rad
RA_NOM = 0.42  # armature resistance, ohm (warm)
LA_NOM = 0.65e-3  # armature inductance, H
V_BRUSH = 0.7  # brush voltage drop, V
V_BUS = 24.0  # H-bridge supply, V
I_MAX = 14.0  # EDCU current limit, A
# Motor's own share of the load (rotor + belt pulley; bearings; brushes)
J_MOTOR = 0.00039
ALPHA_MOTOR = 0.00006
BETA_MOTOR = 0.012


def nominal_params() -> tuple[float, ...]:
    """Healthy fleet-nominal (J_c, alpha_c, beta_c, J_o, alpha_o, beta_o) at the motor.

    The spindle-side values are the paper's Table 4 'Normal' column; referred through the
    belt reduction N they become J/N^2, alpha/N^2, beta/N, to which the motor's own rotor
    inertia, bearing viscous friction and brush friction are added.
    """
    jc, ac, bc, jo, ao, bo = TABLE4["normal"]
    n2 = GEAR * GEAR
    return (
        J_MOTOR + jc / n2,
        ALPHA_MOTOR + ac / n2,
        BETA_MOTOR + bc / GEAR,
        J_MOTOR + jo / n2,
        ALPHA_MOTOR + ao / n2,
        BETA_MOTOR + bo / GEAR,
    )


# Door mechanics (leaf position p in m, 0 = closed, p_b = open against the buffer)
P_SEAL = 0.008  # seal compression zone at the closed end, m
F_SEAL = 120.0  # total seal force at full compression (both leaves), N
P_LOCK = 0.012  # locking section of the spindle (small helix angle) at the closed end, m
TAU_LOCK = 0.12  # extra friction in the locking section, N m
K_HARD, C_HARD = 200.0, 0.8  # closed hard stop, N m/rad and N m s/rad (motor shaft)
K_BUF, C_BUF = 10.0, 0.1  # rubber buffer at the open end, N m/rad and N m s/rad
STRIBECK = 0.3  # breakaway friction = (1 + STRIBECK) * beta near standstill
U_STRIBECK = 1.0  # Stribeck speed, rad/s
U_BAND = 0.07  # Karnopp stick band, rad/s
# Position-dependent signatures (amplitudes at severity 1, N m at the motor)
# Healthy position-dependent friction (amplitude N m, wavelength m): the first term comes
# from the guide-rail design and is common to the fleet, the others are door-specific.
WAVE = ((0.008, 0.23), (0.003, 0.23), (0.004, 0.071))
ROLLER_BUMP, ROLLER_CIRC, ROLLER_WIDTH = 0.16, math.pi * 0.040, 0.006
NUT_RIPPLE, NUT_H2 = 0.03, 0.3  # once per spindle revolution, plus 30 % second harmonic
NUT_HARMONICS = (1.0, 2.0)  # harmonics of the spindle revolution of the two ripple terms
# Structure switches (physics variants, physics.py): the defaults are the model above.
CONTROL = "cascade"  # "cascade" (speed PI -> current PI) or "voltage" (speed PI -> voltage)
ANTIWINDUP = "backcalc"  # "backcalc" (back-calculation) or "clamp" (conditional integration)
FRICTION = "karnopp"  # "karnopp" (stick band) or "tanh" (smooth sign, no sticking)
TANH_SPEED = 0.2  # rad/s, speed scale of the tanh friction law
PHYSICS = None  # the drawn physics variant (dict) when one is applied; see physics.py
LUBE_NOISE = ((0.012, 0.0071), (0.009, 0.0113), (0.007, 0.0187))
OBSTRUCTION, OBSTRUCTION_LEN, OBSTRUCTION_EDGE = 0.20, 0.20, 0.010
MOTOR_RIPPLE, MOTOR_H3 = 0.02, 0.3  # once per motor revolution, plus 30 % third harmonic

# EDCU motion profile
T_DELAY = 0.04  # command to motor start, s (recorded)
T_POST = 0.12  # recorded after the motor is switched off, s
ACC_FRACTION = 0.30  # acceleration (and deceleration) share of the main move
JERK_FRACTION = 0.40  # jerk ramp share of each acceleration phase
CREEP = {  # direction: (creep distance before the end contact m, creep speed m/s)
    "open": (0.015, 0.05),
    "close": (0.030, 0.06),
}
OVERTRAVEL = 0.003  # the creep target lies this far beyond the end contact, m
STALL_SPEED, STALL_TIME, STALL_ARM = 0.5, 0.04, 0.3  # rad/s, s, s after motor start
TIMEOUT_EXTRA = 1.0  # EDCU gives up this long after the profile time, s
TICK_MAX = 250e-6  # controller/integrator tick: the sample period split into n <= 250 us
BATCH = 600  # strokes simulated together (vectorised); does not change the output

# Controller tuning (continuous-time, on fleet-nominal parameters)
_J_NOMINAL = 0.5 * (nominal_params()[0] + nominal_params()[3])
W_CURRENT = 2.0 * math.pi * 400.0
W_SPEED = 2.0 * math.pi * 12.0
W_OBS = 2.0 * math.pi * 60.0


def controller_gains() -> dict:
    """Loop gains from the (nominal) motor constants and the loop bandwidths."""
    return {
        "kx": 20.0,  # position loop, 1/s
        "kpu": _J_NOMINAL * W_SPEED / KT_NOM,  # speed loop, A s/rad
        "kiu": _J_NOMINAL * W_SPEED / KT_NOM * W_SPEED / 5.0,  # A/rad
        "kpi": LA_NOM * W_CURRENT,  # current loop, V/A
        "kii": RA_NOM * W_CURRENT,  # V/(A s)
        "kaw": W_CURRENT,  # back-calculation anti-windup, 1/s
        "k1": 2.0 * 0.8 * W_OBS,  # encoder tracking observer
        "k2": W_OBS * W_OBS,
    }


GAINS = controller_gains()

# Sensors (ADC ranges give power-of-two LSBs, so quantized values print exactly)
I_LSB, V_LSB, ADC_MIN, ADC_MAX = 2.0**-7, 2.0**-6, -2048, 2047  # 12 bit, +-16 A, +-32 V
SIGMA_I, SIGMA_V = 0.035, 0.06  # white noise at noise scale 1, A and V

# Variation (log-normal standard deviations at --variation 1)
DOOR_SD = {"J": 0.015, "alpha": 0.04, "beta": 0.02, "Kt": 0.01, "Ra": 0.03, "La": 0.05}
OP_SD = {"J": 0.005, "alpha": 0.02, "beta": 0.01, "Ra": 0.04, "Vbus": 0.02}
DIR_CORR_DOOR, DIR_CORR_OP = 0.7, 0.5  # correlation of close/open variations
TRAVEL_RANGE = (0.665, 0.690)  # leaf stroke, m

PRESETS = {
    "train": {"operations": 140, "mix": "normal=5,roller=1,nut=1", "labels": "shown"},
    "test": {"operations": 600, "mix": "normal=1,roller=1,nut=1", "labels": "hidden"},
}
DEFAULTS = {"operations": 60, "mix": "normal=1,roller=1,nut=1", "labels": "shown"}


class UsageError(Exception):
    """Bad command-line input; the message says what was expected."""


# --------------------------------------------------------------------------------------
# Fleet, operations, strokes
# --------------------------------------------------------------------------------------
@dataclass
class Door:
    door_id: int
    travel: float  # leaf stroke to the buffer contact, m
    kt: float
    ra: float
    la: float
    params: tuple[float, ...]  # healthy (J_c, alpha_c, beta_c, J_o, alpha_o, beta_o)
    enc_phase: float
    wave_phase: tuple[float, float]
    roller_phase: float
    nut_phase: tuple[float, float]
    obstruction_at: float


@dataclass
class Operation:
    op_id: int
    door: Door
    profile: float
    label: str
    severity: float
    params: tuple[float, ...] = ()  # true parameters of this operation
    ra: float = 0.0
    vbus: float = 0.0
    lube_phase: tuple[float, ...] = ()
    index: int = 0  # index in generation order (seeds the per-stroke noise)


@dataclass
class Config:
    out: str
    seed: int
    fleet_seed: int
    doors: int
    operations: int
    mix: dict
    profiles: list
    severity: tuple
    sample_period_ns: int
    labels: str
    variation: float
    noise: float
    unmodelled: float
    ideal_sensors: bool
    preset: str | None
    argv: list = field(default_factory=list)


def _correlated(rng, sd, rho):
    """Two log-normal factors (close, open) with correlation rho."""
    z0, z1, z2 = rng.standard_normal(3)
    a = math.sqrt(rho)
    b = math.sqrt(1.0 - rho)
    return math.exp(sd * (a * z0 + b * z1)), math.exp(sd * (a * z0 + b * z2))


def _dir_factors(rng, sds, rho):
    """Multipliers for (J_c, alpha_c, beta_c, J_o, alpha_o, beta_o)."""
    jc, jo = _correlated(rng, sds["J"], rho)
    ac, ao = _correlated(rng, sds["alpha"], rho)
    bc, bo = _correlated(rng, sds["beta"], rho)
    return (jc, ac, bc, jo, ao, bo)


def make_fleet(fleet_seed: int, n_doors: int, variation: float) -> list[Door]:
    """The doors of the fleet; they depend on the fleet seed only, not on --seed."""
    rng = np.random.default_rng(np.random.SeedSequence([fleet_seed, 0x1D5]))
    nominal = nominal_params()
    door_sd = {k: v * variation for k, v in DOOR_SD.items()}
    common_phase = float(rng.uniform(0, 2 * math.pi))
    doors = []
    for k in range(n_doors):
        f = _dir_factors(rng, door_sd, DIR_CORR_DOOR)
        z = rng.standard_normal(3)
        doors.append(
            Door(
                door_id=k + 1,
                travel=float(rng.uniform(*TRAVEL_RANGE)) if variation > 0 else 0.675,
                kt=KT_NOM * math.exp(door_sd["Kt"] * z[0]),
                ra=RA_NOM * math.exp(door_sd["Ra"] * z[1]),
                la=LA_NOM * math.exp(door_sd["La"] * z[2]),
                params=tuple(p * m for p, m in zip(nominal, f)),
                enc_phase=float(rng.uniform()),
                wave_phase=(common_phase,) + tuple(float(x) for x in rng.uniform(0, 2 * math.pi, 2)),
                roller_phase=float(rng.uniform(0, ROLLER_CIRC)),
                nut_phase=tuple(float(x) for x in rng.uniform(0, 2 * math.pi, 2)),
                obstruction_at=float(rng.uniform(0.15, 0.30)),
            )
        )
    return doors


def allocate(total: int, weights: list[float]) -> list[int]:
    """Split total into integer counts proportional to weights (largest remainder)."""
    wsum = sum(weights)
    exact = [total * w / wsum for w in weights]
    counts = [math.floor(e) for e in exact]
    order = sorted(range(len(weights)), key=lambda j: (-(exact[j] - counts[j]), j))
    for j in order[: total - sum(counts)]:
        counts[j] += 1
    return counts


def plan(cfg: Config, fleet: list[Door]) -> list[Operation]:
    """Operations in manifest order (shuffled), with their true parameters."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 1]))
    classes = list(cfg.mix)
    per_class = allocate(cfg.operations, [cfg.mix[c] for c in classes])
    ops = []
    for cls, n in zip(classes, per_class):
        for prof, m in zip(cfg.profiles, allocate(n, [1.0] * len(cfg.profiles))):
            for _ in range(m):
                sev = 0.0 if cls == "normal" else float(rng.uniform(*cfg.severity))
                door = fleet[int(rng.integers(len(fleet)))]
                ops.append(Operation(0, door, prof, cls, sev))
    order = rng.permutation(len(ops))
    ops = [ops[j] for j in order]
    op_sd = {k: v * cfg.variation for k, v in OP_SD.items()}
    for k, op in enumerate(ops):
        op.op_id = k + 1
        op.index = k
        r = np.random.default_rng(np.random.SeedSequence([cfg.seed, 2, k]))
        f = _dir_factors(r, op_sd, DIR_CORR_OP)
        z = r.standard_normal(2)
        ratios = RATIOS.get(op.label, (1.0,) * 6)
        op.params = tuple(
            p * m * (1.0 + op.severity * (q - 1.0))
            for p, m, q in zip(op.door.params, f, ratios)
        )
        op.ra = op.door.ra * math.exp(op_sd["Ra"] * z[0])
        op.vbus = V_BUS * math.exp(op_sd["Vbus"] * z[1])
        op.lube_phase = tuple(float(x) for x in r.uniform(0, 2 * math.pi, 3))
    return ops


# --------------------------------------------------------------------------------------
# EDCU reference trajectory
# --------------------------------------------------------------------------------------
def _transition(tau, T, tj, v0, v1):
    """Jerk-limited speed transition v0 -> v1 over T with jerk ramps tj (trapezoidal a)."""
    ap = (v1 - v0) / (T - tj)
    return np.where(
        tau < tj,
        v0 + ap * tau * tau / (2 * tj),
        np.where(
            tau <= T - tj,
            v0 + ap * (tj / 2 + tau - tj),
            v1 - ap * (T - tau) ** 2 / (2 * tj),
        ),
    )


def reference(travel: float, profile: float, direction: str, dt: float, n_ticks: int):
    """EDCU reference (x, u, a) in motor rad along the stroke, on the tick grid.

    S-curve main move 0 -> V -> creep speed, then creep to OVERTRAVEL beyond the end
    contact, then hold. The main move lasts profile - T_DELAY - creep time, so the door
    reaches its end contact at about the profile time.
    """
    creep_d, creep_u = CREEP[direction]
    total = (travel + OVERTRAVEL) * KAPPA
    d_main = (travel - creep_d) * KAPPA
    uc = creep_u * KAPPA
    t_main = profile - T_DELAY - creep_d / creep_u
    ta = ACC_FRACTION * t_main
    tj = JERK_FRACTION * ta
    vmax = (d_main - uc * ta / 2) / (t_main - ta)
    t = np.arange(n_ticks) * dt
    tau = t - T_DELAY
    u = np.where(
        tau < ta,
        _transition(np.clip(tau, 0, ta), ta, tj, 0.0, vmax),
        np.where(
            tau < t_main - ta,
            vmax,
            np.where(
                tau < t_main,
                _transition(np.clip(tau - (t_main - ta), 0, ta), ta, tj, vmax, uc),
                uc,
            ),
        ),
    )
    u = np.where(tau < 0, 0.0, u)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * dt)))
    a = np.gradient(u, dt)
    done = x >= total  # creep target reached: hold (no acceleration feed-forward spike)
    x = np.where(done, total, x)
    u = np.where(done, 0.0, u)
    a = np.where(done, 0.0, a)
    return x, u, a, vmax


# --------------------------------------------------------------------------------------
# Simulation of a batch of strokes
# --------------------------------------------------------------------------------------
def _discretise(kt, ra, la, j, alpha, dt):
    """Exact zero-order-hold discretisation of the linear part.

    State (i, u, x), inputs (v_eff, tau): La i' = v_eff - Ra i - Ke u,
    J u' = Kt i - alpha u + tau, x' = u.
    """
    m = np.zeros((5, 5))
    m[0, 0], m[0, 1], m[0, 3] = -ra / la, -kt / la, 1.0 / la
    m[1, 0], m[1, 1], m[1, 4] = kt / j, -alpha / j, 1.0 / j
    m[2, 1] = 1.0
    e = expm(m * dt)
    return e[:3, :3], e[:3, 3:]


def _smooth_below(p, edge, width):
    """1 for p < edge - width, 0 for p > edge, raised-cosine between."""
    s = np.clip((edge - p) / width, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(math.pi * s)


def position_tables(strokes: list[dict], cfg: Config, grid: np.ndarray):
    """Per-stroke tables over leaf position p (m) of the position-dependent torques.

    Returns (friction, conservative), each (B, len(grid)): the extra Coulomb-type friction
    magnitude (locking section, track waviness, fault signatures; N m at the motor) and
    the seal force along +p (N m at the motor). Linear interpolation between grid points.
    """
    um = cfg.unmodelled
    B = len(strokes)
    p = grid[None, :]

    def col(key):
        return np.array([s[key] for s in strokes], dtype=float)[:, None]

    fr = np.zeros((B, len(grid)))
    fr += TAU_LOCK * um * _smooth_below(p, P_LOCK, 0.003)
    for q, (amp, lam) in enumerate(WAVE):
        fr += amp * um * np.sin(2 * math.pi / lam * p + col(f"wave_ph{q}"))
    roller = col("roller") * ROLLER_BUMP * um
    if roller.any():
        xi = np.mod(p - col("roller_ph"), ROLLER_CIRC)
        bump = np.where(xi < ROLLER_WIDTH, 0.5 - 0.5 * np.cos(2 * math.pi * xi / ROLLER_WIDTH), 0.0)
        fr += roller * bump
    nut = col("nut") * NUT_RIPPLE * um
    if nut.any():
        psi = p * (2 * math.pi / LEAD)
        h1, h2 = NUT_HARMONICS
        fr += nut * (np.sin(h1 * psi + col("nut_ph0")) + NUT_H2 * np.sin(h2 * psi + col("nut_ph1")))
    lube = col("lube") * um
    if lube.any():
        for q, (amp, lam) in enumerate(LUBE_NOISE):
            fr += lube * amp * np.sin(2 * math.pi / lam * p + col(f"lube_ph{q}"))
    mw = col("motor") * MOTOR_RIPPLE * um
    if mw.any():
        th = p * KAPPA
        fr += mw * (np.sin(th + col("motor_ph")) + MOTOR_H3 * np.sin(3 * th + col("nut_ph1")))
    obs = col("obstruction") * OBSTRUCTION * um
    if obs.any():
        a = col("obs_at")
        inside = _smooth_below(p, a + OBSTRUCTION_LEN, OBSTRUCTION_EDGE) * (
            1.0 - _smooth_below(p, a + OBSTRUCTION_EDGE, OBSTRUCTION_EDGE)
        )
        fr += obs * inside
    cons = np.broadcast_to(F_SEAL / P_SEAL / KAPPA * um * np.maximum(P_SEAL - p, 0.0), (B, len(grid)))
    return fr, np.ascontiguousarray(cons)


GRID_STEP = 0.25e-3  # m, position table resolution
GRID_LO = -0.005  # m (a whole number of steps, so that 0 and P_SEAL are grid points)


def simulate(strokes: list[dict], cfg: Config, progress=None):
    """Simulate strokes together (vectorised over the batch); return per-stroke records.

    Each record is (current_a, voltage_v, angle_rad) numpy arrays at the sample times
    k * sample_period, k = 0..n-1. Per tick (dt = sample period / n <= 250 us): sensors
    and the EDCU loops, then an exact zero-order-hold step of the linear motor + load,
    with the friction, seal, stop and buffer torques held over the tick.
    """
    B = len(strokes)
    ts = cfg.sample_period_ns * 1e-9
    nsub = max(1, math.ceil(ts / TICK_MAX - 1e-9))
    dt = ts / nsub
    t_end_max = max(T_DELAY + s["op"].profile + TIMEOUT_EXTRA for s in strokes)
    n_ticks = int(math.ceil((t_end_max + T_POST) / dt)) + 2
    n_samp_max = int((t_end_max + T_POST) / ts) + 2

    def col(key):
        return np.array([s[key] for s in strokes], dtype=float)

    d = col("d")
    kt, j, beta = col("kt"), col("J"), col("beta")
    vbus, p0, pb = col("vbus"), col("p0"), col("travel")
    um = cfg.unmodelled
    # exact discretisation per stroke: (i, u, x)+ = M @ (i, u, v_eff, tau) (+ x)
    M = np.empty((3, 4, B))
    for b, s in enumerate(strokes):
        phi, gam = _discretise(s["kt"], s["ra"], s["la"], s["J"], s["alpha"], dt)
        M[:, :2, b] = phi[:, :2]
        M[:, 2:, b] = gam
    Z = np.empty((4, B))
    # reference trajectories, one per distinct (door, direction, profile)
    keys = sorted({(s["op"].door.door_id, s["dir"], s["op"].profile) for s in strokes})
    kidx = {k: n for n, k in enumerate(keys)}
    XR = np.empty((n_ticks, len(keys)))
    UR = np.empty_like(XR)
    AR = np.empty_like(XR)
    travel_of = {s["op"].door.door_id: s["travel"] for s in strokes}
    for (door_id, direction, prof), n in kidx.items():
        x, u, a, _ = reference(travel_of[door_id], prof, direction, dt, n_ticks)
        XR[:, n], UR[:, n], AR[:, n] = x, u, a
    key = np.array([kidx[(s["op"].door.door_id, s["dir"], s["op"].profile)] for s in strokes])
    # position tables
    n_grid = int(math.ceil((float(pb.max()) + 0.02 - GRID_LO) / GRID_STEP)) + 2
    grid = GRID_LO + GRID_STEP * np.arange(n_grid)
    fr_tab, cons_tab = position_tables(strokes, cfg, grid)
    fr0 = fr_tab.ravel()
    fr1 = np.diff(fr_tab, axis=1, append=fr_tab[:, -1:]).ravel()
    c0 = cons_tab.ravel()
    c1 = np.diff(cons_tab, axis=1, append=cons_tab[:, -1:]).ravel()
    base = np.arange(B) * n_grid
    inv_step = 1.0 / GRID_STEP
    d_beta_s = beta * STRIBECK * um
    # controller constants
    g = GAINS
    dt_k1, dt_k2 = dt * g["k1"], dt * g["k2"]
    kx, kpu, kpi, ktn = g["kx"], g["kpu"], g["kpi"], KT_NOM
    dt_kiu, dt_kii, dt_kaw = dt * g["kiu"], dt * g["kii"], dt * g["kaw"]
    ff = _J_NOMINAL / KT_NOM
    neg_vbus = -vbus
    cascade, backcalc, ra_n = CONTROL == "cascade", ANTIWINDUP == "backcalc", RA_NOM
    # states
    i = np.zeros(B)
    u = np.zeros(B)
    x = np.zeros(B)
    xo = np.zeros(B)
    uo = np.zeros(B)
    iu = np.zeros(B)
    ii = np.zeros(B)
    stall = np.zeros(B)
    v = np.zeros(B)
    off = np.zeros(B, dtype=bool)
    any_off = False
    t_off = np.full(B, np.inf)
    theta0 = p0 * KAPPA
    enc = col("enc_phase")
    ideal = cfg.ideal_sensors
    cnt0 = theta0 / ENC_Q if ideal else np.floor(theta0 / ENC_Q + enc)
    dq = d * ENC_Q
    d_inv_kappa = d / KAPPA
    rec_i = np.zeros((n_samp_max, B))
    rec_v = np.zeros((n_samp_max, B))
    rec_a = np.zeros((n_samp_max, B))
    n_samp = np.zeros(B, dtype=int)
    noise_on = cfg.noise > 0 and not ideal
    gens = [np.random.default_rng(np.random.SeedSequence(s["noise_seed"])) for s in strokes]
    BLK = 2000
    ni = nv = None
    t_arm = T_DELAY + STALL_ARM
    timeout = col("timeout")
    t_timeout = float(timeout.min())
    step_report = max(1, n_ticks // 50)
    for k in range(n_ticks):
        t = k * dt
        if noise_on and k % BLK == 0:
            ni = np.stack([gg.standard_normal(BLK) for gg in gens], axis=1) * (SIGMA_I * cfg.noise)
            nv = np.stack([gg.standard_normal(BLK) for gg in gens], axis=1) * (SIGMA_V * cfg.noise)
        # --- sensors: 12-bit current ADC, quadrature encoder
        i_abs = d * i
        if ideal:
            cnt = (theta0 + d * x) / ENC_Q
        else:
            if noise_on:
                i_abs += ni[k % BLK]
            i_abs = np.minimum(np.maximum(np.rint(i_abs * (1 / I_LSB)), ADC_MIN), ADC_MAX)
            i_abs *= I_LSB
            cnt = np.floor((theta0 + d * x) * (1 / ENC_Q) + enc)
        x_m = (cnt - cnt0) * dq
        # --- encoder tracking observer (speed estimate)
        e = x_m - xo
        xo += dt * uo + dt_k1 * e
        uo += dt_k2 * e
        # --- EDCU: position P -> speed PI -> current PI, back-calculation anti-windup
        if t >= T_DELAY:
            eu = UR[k][key] + kx * (XR[k][key] - x_m) - uo
            ir_un = kpu * eu + iu + ff * AR[k][key]
            ir = np.minimum(np.maximum(ir_un, -I_MAX), I_MAX)
            if cascade:
                if backcalc:
                    iu += dt_kiu * eu + dt_kaw * (ir - ir_un)
                else:
                    iu += dt_kiu * eu * (ir == ir_un)
                ei = ir - d * i_abs
                v_un = kpi * ei + ii + ktn * uo
                v = np.minimum(np.maximum(v_un, neg_vbus), vbus)
                if backcalc:
                    ii += dt_kii * ei + dt_kaw * (v - v_un)
                else:
                    ii += dt_kii * ei * (v == v_un)
            else:  # no current loop: the current reference through Ra, plus back-EMF
                v_un = ra_n * ir + ktn * uo
                v = np.minimum(np.maximum(v_un, neg_vbus), vbus)
                if backcalc:
                    iu += dt_kiu * eu + dt_kaw * (ir - ir_un + (v - v_un) * (1.0 / ra_n))
                else:
                    iu += dt_kiu * eu * ((ir == ir_un) & (v == v_un))
            # end of stroke: stopped against the end for STALL_TIME, or timeout
            if t > t_arm:
                stall = (stall + dt) * (uo < STALL_SPEED)
                newly = stall >= STALL_TIME
                if t >= t_timeout:
                    newly |= t >= timeout
                newly &= ~off
                if newly.any():
                    off |= newly
                    any_off = True
                    t_off = np.where(newly, t, t_off)
            if any_off:
                v = np.where(off, 0.0, v)
                iu = np.where(off, 0.0, iu)
                ii = np.where(off, 0.0, ii)
        # --- record (before this tick's update, the voltage applied during the tick)
        if k % nsub == 0:
            m = k // nsub
            if m < n_samp_max:
                v_abs = d * v
                if not ideal:
                    if noise_on:
                        v_abs += nv[k % BLK]
                    v_abs = np.minimum(np.maximum(np.rint(v_abs * (1 / V_LSB)), ADC_MIN), ADC_MAX)
                    v_abs *= V_LSB
                rec_i[m] = i_abs
                rec_v[m] = v_abs
                rec_a[m] = cnt * ENC_Q
                if any_off:
                    n_samp = np.where(t <= t_off + T_POST + 1e-12, m + 1, n_samp)
                else:
                    n_samp[:] = m + 1
        if any_off and off.all() and t > float(t_off.max()) + T_POST:
            break
        # --- mechanics: position-dependent torques, held over the tick
        p = p0 + d_inv_kappa * x
        sg = np.minimum(np.maximum((p - GRID_LO) * inv_step, 0.0), n_grid - 1.0)
        k0 = sg.astype(np.intp)
        frac = sg - k0
        k0 += base
        fr = beta + fr0[k0] + fr1[k0] * frac + d_beta_s * np.exp(u * u * (-1 / U_STRIBECK**2))
        t_cons = d * (c0[k0] + c1[k0] * frac)  # seals, along the stroke
        near = (p < 0.0) | (p > pb)
        if near.any():  # closed hard stop and open buffer (spring-dampers, one-sided)
            up = d * u
            pen_c = np.maximum(-p, 0.0) * KAPPA
            pen_o = np.maximum(p - pb, 0.0) * KAPPA
            hard = np.maximum(K_HARD * pen_c - C_HARD * up, 0.0) * (pen_c > 0)
            buf = np.maximum(K_BUF * pen_o + C_BUF * up, 0.0) * (pen_o > 0)
            t_cons += d * (hard - buf)
        fr = np.maximum(fr, 0.0)
        moving = np.abs(u) > U_BAND
        if FRICTION == "tanh":
            fric = fr * np.tanh(u * (1.0 / TANH_SPEED))
        elif moving.all():
            fric = fr * np.sign(u)
        else:  # Karnopp stick band: friction holds the door up to the breakaway level
            hold = kt * i + t_cons + j * u / dt
            fric = np.where(moving, fr * np.sign(u), np.minimum(np.maximum(hold, -fr), fr))
        Z[0] = i
        Z[1] = u
        Z[2] = v - V_BRUSH * np.tanh(i * (1 / 0.3))
        Z[3] = t_cons - fric
        nxt = (M * Z).sum(axis=1)
        i = nxt[0]
        u = nxt[1]
        x = x + nxt[2]
        if progress is not None and k % step_report == 0:
            progress(k / n_ticks)
    rec_i += 0.0  # -0.0 -> 0.0 (the files never show a negative zero)
    rec_v += 0.0
    rec_a += 0.0
    out = []
    for b in range(B):
        n = n_samp[b]
        out.append((rec_i[:n, b].copy(), rec_v[:n, b].copy(), rec_a[:n, b].copy()))
    return out


def stroke_specs(ops: list[Operation], cfg: Config) -> list[dict]:
    """One dict per stroke (open, then close for each operation)."""
    specs = []
    for op in ops:
        jc, ac, bc, jo, ao, bo = op.params
        door = op.door
        for direction, dsign, (jj, aa, bb) in (
            ("open", 1.0, (jo, ao, bo)),
            ("close", -1.0, (jc, ac, bc)),
        ):
            specs.append(
                {
                    "op": op,
                    "dir": direction,
                    "d": dsign,
                    "J": jj,
                    "alpha": aa,
                    "beta": bb,
                    "kt": door.kt,
                    "ra": op.ra,
                    "la": door.la,
                    "vbus": op.vbus,
                    "travel": door.travel,
                    "p0": 0.0 if direction == "open" else door.travel,
                    "enc_phase": door.enc_phase,
                    "wave_ph0": door.wave_phase[0],
                    "wave_ph1": door.wave_phase[1],
                    "wave_ph2": door.wave_phase[2],
                    "roller": op.severity if op.label == "roller" else 0.0,
                    "roller_ph": door.roller_phase,
                    "nut": op.severity if op.label == "nut" else 0.0,
                    "nut_ph0": door.nut_phase[0],
                    "nut_ph1": door.nut_phase[1],
                    "lube": op.severity if op.label == "lubrication" else 0.0,
                    "lube_ph0": op.lube_phase[0],
                    "lube_ph1": op.lube_phase[1],
                    "lube_ph2": op.lube_phase[2],
                    "obstruction": op.severity if op.label == "obstruction" else 0.0,
                    "motor": op.severity if op.label == "motor_wear" else 0.0,
                    "motor_ph": 2.0 * math.pi * door.enc_phase,
                    "obs_at": door.obstruction_at,
                    "timeout": T_DELAY + op.profile + TIMEOUT_EXTRA,
                    "noise_seed": [cfg.seed, 3, op.index, 0 if direction == "open" else 1],
                }
            )
    return specs


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------
MANIFEST_HEADER = "operation_id,door_id,direction,profile_s,label,file"
STROKE_HEADER = "time_s,current_a,voltage_v,angle_rad"
TRUTH_HEADER = "operation_id,direction,J,alpha,beta,Ke"
ANSWERS_HEADER = "operation_id,label,severity"
OUTPUT_FILES = ("manifest.csv", "truth.csv", "answers.csv", "dataset.toml", "indsim.json", "events.csv", "physics.json")


def _options_without_out(argv: list) -> list:
    """The command-line options minus --out (so that the bytes do not depend on DIR)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--out":
            skip = True
        elif not arg.startswith("--out="):
            out.append(arg)
    return out


def _fmt(x: float) -> str:
    return repr(float(x))


def write_stroke(path: str, times: list[str], rec) -> int:
    cur, vol, ang = rec
    n = len(cur)
    body = "\n".join(
        map(",".join, zip(times[:n], map(repr, cur.tolist()), map(repr, vol.tolist()), map(repr, ang.tolist())))
    )
    data = STROKE_HEADER + "\n" + body + "\n"
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(data)
    return len(data)


def prepare_out(out: str, force: bool) -> None:
    if os.path.exists(out) and not os.path.isdir(out):
        raise UsageError(f"--out {out}: exists and is not a directory")
    if os.path.isdir(out) and os.listdir(out):
        if not force:
            raise UsageError(
                f"--out {out}: directory is not empty; choose an empty or new directory, "
                "or pass --force to replace an earlier indsim dataset there"
            )
        for name in os.listdir(out):
            if name not in OUTPUT_FILES and name != "strokes":
                raise UsageError(
                    f"--out {out}: --force only replaces indsim datasets, but the "
                    f"directory holds {name!r}, which indsim does not write"
                )
        sdir = os.path.join(out, "strokes")
        if os.path.isdir(sdir):
            for name in os.listdir(sdir):
                if not name.endswith(".csv"):
                    raise UsageError(f"--out {out}: strokes/ holds {name!r}, not an indsim file")
            for name in os.listdir(sdir):
                os.remove(os.path.join(sdir, name))
        for name in OUTPUT_FILES:
            if os.path.exists(os.path.join(out, name)):
                os.remove(os.path.join(out, name))
    os.makedirs(os.path.join(out, "strokes"), exist_ok=True)


class Progress:
    """A plain text progress bar on stderr (only when stderr is a terminal or forced)."""

    def __init__(self, total: int, enabled: bool):
        self.total = total
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last = -1.0

    def show(self, done: float, what: str) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.2 and done < self.total:
            return
        self.last = now
        frac = min(1.0, done / self.total) if self.total else 1.0
        w = 30
        bar = "#" * int(frac * w) + "-" * (w - int(frac * w))
        el = now - self.t0
        eta = el / frac - el if frac > 0.02 else float("nan")
        sys.stderr.write(f"\r  {what:<10} [{bar}] {done:7.1f}/{self.total} strokes  {el:5.1f} s  eta {eta:5.1f} s ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def simulate_and_write(cfg: Config, specs: list[dict], progress: bool) -> tuple[dict, int, int]:
    """Simulate every stroke of specs in batches and write strokes/NNNNNN-DIR.csv.

    Returns (relative path per spec index, bytes written, samples written).
    """
    ts = cfg.sample_period_ns * 1e-9
    n_times = int((max(cfg.profiles) + T_DELAY + TIMEOUT_EXTRA + T_POST) / ts) + 3
    times = [repr((m * cfg.sample_period_ns) / 1e9) for m in range(n_times)]
    # batches of at most BATCH strokes, sorted by profile setting (similar lengths)
    order = sorted(range(len(specs)), key=lambda s: (specs[s]["op"].profile, s))
    batches = [order[k : k + BATCH] for k in range(0, len(order), BATCH)]
    bar = Progress(len(specs), progress)
    done = 0
    nbytes = 0
    samples = 0
    paths = {}
    for batch in batches:
        recs = simulate(
            [specs[s] for s in batch],
            cfg,
            progress=lambda f, base=done, n=len(batch): bar.show(base + f * n, "simulating"),
        )
        for s, rec in zip(batch, recs):
            sp = specs[s]
            rel = f"strokes/{sp['op'].op_id:06d}-{sp['dir']}.csv"
            nbytes += write_stroke(os.path.join(cfg.out, rel), times, rec)
            samples += len(rec[0])
            paths[s] = rel
        done += len(batch)
        bar.show(done, "simulating")
    bar.close()
    return paths, nbytes, samples


def generate(cfg: Config, force: bool = False, progress: bool = False, log=print) -> dict:
    """Simulate and write a dataset; return a summary dict."""
    t0 = time.perf_counter()
    prepare_out(cfg.out, force)
    fleet = make_fleet(cfg.fleet_seed, cfg.doors, cfg.variation)
    ops = plan(cfg, fleet)
    specs = stroke_specs(ops, cfg)
    ts = cfg.sample_period_ns * 1e-9
    paths, nbytes, samples = simulate_and_write(cfg, specs, progress)
    # manifest, truth, answers
    man = [MANIFEST_HEADER]
    tru = [TRUTH_HEADER]
    ans = [ANSWERS_HEADER]
    for s, sp in enumerate(specs):
        op = sp["op"]
        label = op.label if cfg.labels == "shown" else ""
        man.append(f"{op.op_id},{op.door.door_id},{sp['dir']},{_fmt(op.profile)},{label},{paths[s]}")
        tru.append(
            f"{op.op_id},{sp['dir']},{_fmt(sp['J'])},{_fmt(sp['alpha'])},{_fmt(sp['beta'])},{_fmt(sp['kt'])}"
        )
    for op in ops:
        ans.append(f"{op.op_id},{op.label},{_fmt(op.severity)}")
    for name, lines in (("manifest.csv", man), ("truth.csv", tru), ("answers.csv", ans)):
        with open(os.path.join(cfg.out, name), "w", encoding="ascii", newline="\n") as f:
            f.write("\n".join(lines) + "\n")
    preset = f"preset={cfg.preset} " if cfg.preset else ""
    source = (
        f"indsim {VERSION} {preset}seed={cfg.seed} fleet_seed={cfg.fleet_seed} "
        f"severity={_fmt(cfg.severity[0])}:{_fmt(cfg.severity[1])} "
        f"sample_period_s={_fmt(ts)} encoder=motor shaft {ENCODER_CPR} counts/rev, "
        f"belt {GEAR}:1 to a {LEAD} m lead spindle"
    )
    with open(os.path.join(cfg.out, "dataset.toml"), "w", encoding="ascii", newline="\n") as f:
        f.write(f"torque_constant = {_fmt(KT_NOM)}\n")
        f.write(f"source = {json.dumps(source)}\n")
    meta = {
        "generator": f"indsim {VERSION}",
        "options": _options_without_out(cfg.argv),
        "seed": cfg.seed,
        "fleet_seed": cfg.fleet_seed,
        "sample_period_s": ts,
        "profiles_s": cfg.profiles,
        "severity": list(cfg.severity),
        "mix": cfg.mix,
        "variation": cfg.variation,
        "noise": cfg.noise,
        "unmodelled": cfg.unmodelled,
        "ideal_sensors": cfg.ideal_sensors,
        "shaft": "motor (encoder and truth.csv are referred to the motor shaft)",
        "gear_motor_per_spindle_rev": GEAR,
        "lead_m": LEAD,
        "encoder_counts_per_rev": ENCODER_CPR,
        "torque_constant_nominal": KT_NOM,
        "nominal_healthy": dict(zip(NAMES, nominal_params())),
        "ratios": {c: dict(zip(NAMES, r)) for c, r in RATIOS.items()},
        "doors": [
            {
                "door_id": dd.door_id,
                "travel_m": dd.travel,
                "Kt": dd.kt,
                "Ra": dd.ra,
                "La": dd.la,
                "healthy": dict(zip(NAMES, dd.params)),
            }
            for dd in fleet
        ],
        "operations": [
            {
                "operation_id": op.op_id,
                "door_id": op.door.door_id,
                "profile_s": op.profile,
                "label": op.label,
                "severity": op.severity,
                "params": dict(zip(NAMES, op.params)),
            }
            for op in ops
        ],
    }
    with open(os.path.join(cfg.out, "indsim.json"), "w", encoding="ascii", newline="\n") as f:
        json.dump(meta, f, indent=1, sort_keys=True)
        f.write("\n")
    write_physics(cfg.out)
    table = {}
    for op in ops:
        table.setdefault(op.label, {}).setdefault(op.profile, 0)
        table[op.label][op.profile] += 1
    summary = {
        "operations": len(ops),
        "strokes": len(specs),
        "samples": samples,
        "bytes": nbytes,
        "seconds": time.perf_counter() - t0,
        "table": table,
    }
    if log is not None:
        report(cfg, summary, log)
    return summary


def report(cfg: Config, s: dict, log) -> None:
    ts = cfg.sample_period_ns * 1e-9
    log(
        f"indsim: wrote {s['operations']} operations ({s['strokes']} strokes, "
        f"{s['samples']} samples, {s['bytes'] / 1e6:.1f} MB of stroke CSV) to {cfg.out} "
        f"in {s['seconds']:.1f} s"
    )
    log(
        f"  seed {cfg.seed}, fleet seed {cfg.fleet_seed} ({cfg.doors} doors), sample period "
        f"{ts * 1e3:g} ms, severity {cfg.severity[0]:g}..{cfg.severity[1]:g}"
    )
    profs = cfg.profiles
    log("  operations   " + "".join(f"{p:>7g} s" for p in profs) + "    total")
    for cls in cfg.mix:
        row = s["table"].get(cls, {})
        log(f"  {cls:<12} " + "".join(f"{row.get(p, 0):>9d}" for p in profs) + f"{sum(row.values()):>9d}")
    lab = "in manifest.csv" if cfg.labels == "shown" else "hidden (manifest label empty)"
    log(f"  labels {lab}; answers.csv holds label and severity of every operation")
    log(
        f"  files: manifest.csv, truth.csv (J, alpha, beta, Ke at the motor shaft), "
        f"answers.csv, dataset.toml (torque_constant = {KT_NOM}), indsim.json, strokes/*.csv"
    )


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
def parse_period(text: str) -> int:
    """'1ms', '256us', '2e-3', '0.004096s' -> nanoseconds."""
    t = text.strip().lower().replace("µ", "u")
    scale = 1e9
    for suffix, sc in (("ns", 1.0), ("us", 1e3), ("ms", 1e6), ("s", 1e9)):
        if t.endswith(suffix):
            t = t[: -len(suffix)]
            scale = sc
            break
    try:
        val = float(t)
    except ValueError:
        raise UsageError(
            f"--sample-period {text!r}: expected a duration such as 1ms, 256us, 2ms or 0.001"
        ) from None
    ns = round(val * scale)
    if not math.isfinite(val) or abs(val * scale - ns) > 1e-6 * max(1.0, ns):
        raise UsageError(f"--sample-period {text!r}: must be a whole number of nanoseconds")
    if not 50_000 <= ns <= 20_000_000:
        raise UsageError(f"--sample-period {text!r}: expected 50us .. 20ms")
    return ns


def parse_severity(text: str) -> tuple[float, float]:
    parts = text.split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"--severity {text!r}: expected LO:HI or one value, e.g. 0.5:1.0") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"--severity {text!r}: expected LO:HI or one value, e.g. 0.15:0.4")
    lo, hi = vals
    if not 0.0 <= lo <= hi <= 2.0:
        raise UsageError(f"--severity {text!r}: need 0 <= LO <= HI <= 2 (1 = the paper's Table 4 shift)")
    return lo, hi


def parse_mix(text: str) -> dict:
    mix = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, w = item.partition("=")
        name = name.strip()
        if name not in CLASSES:
            raise UsageError(f"--mix {text!r}: unknown class {name!r}; known: {', '.join(CLASSES)}")
        try:
            wv = float(w) if sep else 1.0
        except ValueError:
            raise UsageError(f"--mix {text!r}: weight of {name!r} is {w!r}, expected a number") from None
        if not (math.isfinite(wv) and wv >= 0):
            raise UsageError(f"--mix {text!r}: weight of {name!r} must be >= 0")
        if name in mix:
            raise UsageError(f"--mix {text!r}: class {name!r} given twice")
        mix[name] = wv
    if not mix or sum(mix.values()) <= 0:
        raise UsageError(f"--mix {text!r}: expected e.g. normal=5,roller=1,nut=1")
    return mix


def parse_profiles(text: str) -> list[float]:
    out = []
    for item in text.split(","):
        try:
            v = float(item)
        except ValueError:
            raise UsageError(f"--profiles {text!r}: {item!r} is not a number of seconds") from None
        if not 2.0 <= v <= 8.0:
            raise UsageError(f"--profiles {text!r}: {item!r} outside the EDCU's 2.0..8.0 s range")
        if v in out:
            raise UsageError(f"--profiles {text!r}: {item!r} given twice")
        out.append(v)
    return out


HELP_EPILOG = f"""\
examples:
  # the training set of issue 6: ~100 healthy operations over the four settings and
  # 5 labelled operations per fault class and setting (severity 50-100 %)
  python tools/indsim/indsim.py --preset train --seed 1 --out /tmp/ind-train
  # the test set: 3 conditions x 4 settings x 50 operations, labels hidden
  python tools/indsim/indsim.py --preset test --seed 2 --out /tmp/ind-test
  # incipient faults (15-40 % of the paper's shifts)
  python tools/indsim/indsim.py --preset test --seed 3 --severity 0.15:0.4 --out /tmp/ind-inc
  # unknown faults for open-set tests
  python tools/indsim/indsim.py --operations 80 --faults lubrication,obstruction --out /tmp/ind-unk

what is written (DIR):
  manifest.csv  {MANIFEST_HEADER}
                one row per stroke; an operation = open + close of the same door
  strokes/*.csv {STROKE_HEADER}
  truth.csv     {TRUTH_HEADER}   (motor shaft: Ke i = J theta'' + alpha theta' + beta d)
  answers.csv   {ANSWERS_HEADER}
  dataset.toml  torque_constant (nominal Kt = Ke, N m/A) and source
  indsim.json   every parameter of the fleet and each operation (provenance)

presets:
  train  {PRESETS['train']['operations']} operations, --mix {PRESETS['train']['mix']}, labels shown
  test   {PRESETS['test']['operations']} operations, --mix {PRESETS['test']['mix']}, labels hidden
  (none) {DEFAULTS['operations']} operations, --mix {DEFAULTS['mix']}, labels shown
  Options given explicitly override the preset. Use the same --fleet-seed for a training
  and a test set so that they describe the same doors (the default does).

fault model: a fault of severity s scales each healthy parameter p to p*(1 + s*(r - 1)),
r the paper's Table 4 fault/normal ratio (roller: J_c 1.152 alpha_c 1.429 beta_c 1.322
J_o 0.982 alpha_o 1.763 beta_o 1.273; nut: J_c 1.313 alpha_c 0.732 beta_c 1.077 J_o 0.564
alpha_o 1.026 beta_o 1.023), plus position-dependent signatures scaled by s: a worn
roller's flat spot (a friction bump every {ROLLER_CIRC * 1000:.0f} mm of travel), drive-nut
wear (torque ripple once per spindle revolution = every {GEAR:g} motor revolutions).
Same seed, same options -> the same bytes. See tools/indsim/README.md.

fleet mode: indsim.py --fleet --help (a fleet's history: door spread, temperature,
growing faults, maintenance events; manifest with started_at and ambient_c; events.csv)
"""


def add_physics_options(ap: argparse.ArgumentParser) -> None:
    grp = ap.add_mutually_exclusive_group()
    grp.add_argument("--variant", type=int, metavar="SEED",
                     help="draw a physics variant (motor, controller, profile, encoder, noise, "
                     "friction, fault shapes; see physics.py) and write it to physics.json")
    grp.add_argument("--physics", metavar="FILE",
                     help="use the physics variant in FILE (a physics.json)")


def apply_physics_options(args) -> None:
    """Apply --variant or --physics to this module's design constants (before simulating)."""
    if args.variant is None and args.physics is None:
        return
    sys.modules.setdefault("indsim", sys.modules[__name__])
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import physics

    if args.variant is not None and args.variant < 0:
        raise UsageError(f"--variant {args.variant}: expected a seed >= 0")
    core = sys.modules[__name__]
    physics.apply(core, physics.draw(args.variant) if args.variant is not None else physics.load(args.physics, core))


def write_physics(out: str) -> None:
    """physics.json: the applied physics variant, when there is one."""
    if PHYSICS is not None:
        with open(os.path.join(out, "physics.json"), "w", encoding="ascii", newline="\n") as f:
            json.dump(PHYSICS, f, indent=1, sort_keys=True)
            f.write("\n")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="indsim.py",
        description=(
            "Simulate electric metro passenger door operations (open + close strokes) with "
            "labelled faults and write a doorwatch dataset. Independent of doorwatch's own "
            "simulator: different motor (24 V, belt drive, encoder on the motor shaft), "
            "cascaded position/speed/current control with an S-curve profile, other noise."
        ),
        epilog=HELP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--out", required=True, metavar="DIR", help="output folder (new or empty)")
    ap.add_argument("--seed", type=int, required=True, metavar="S",
                    help="seed of operations, severities and noise (same seed -> same bytes)")
    ap.add_argument("--preset", choices=sorted(PRESETS), help="train or test set of issue 6")
    ap.add_argument("--operations", type=int, metavar="N",
                    help="number of operations, split over classes (by --mix) and settings")
    grp = ap.add_mutually_exclusive_group()
    grp.add_argument("--mix", metavar="SPEC",
                     help="class weights, e.g. normal=5,roller=1,nut=1 (classes: "
                     + ", ".join(CLASSES) + ")")
    grp.add_argument("--faults", metavar="LIST",
                     help="fault classes, each with the weight the preset gives one fault "
                     "(normal keeps its weight), e.g. roller,nut,lubrication")
    ap.add_argument("--profiles", default="2.5,3.0,3.5,4.0", metavar="LIST",
                    help="EDCU open/close time settings in s (default: %(default)s)")
    ap.add_argument("--severity", default="0.5:1.0", metavar="LO:HI",
                    help="fault severity, uniform in [LO, HI]; 1 = the paper's Table 4 shift "
                    "(default: %(default)s; incipient: 0.15:0.4)")
    ap.add_argument("--sample-period", default="1ms", metavar="T",
                    help="recording sample period, e.g. 1ms, 256us, 2ms, 4.096ms "
                    "(default: %(default)s)")
    ap.add_argument("--labels", choices=("shown", "hidden"),
                    help="write labels into manifest.csv or leave them empty "
                    "(default: hidden for --preset test, else shown)")
    ap.add_argument("--doors", type=int, default=6, metavar="N",
                    help="doors in the fleet (default: %(default)s)")
    ap.add_argument("--fleet-seed", type=int, default=7, metavar="S",
                    help="seed of the door-to-door variation (default: %(default)s)")
    ap.add_argument("--variation", type=float, default=1.0, metavar="X",
                    help="scale of door-to-door and operation-to-operation variation "
                    "(0 = every operation nominal; default: %(default)s)")
    ap.add_argument("--noise", type=float, default=1.0, metavar="X",
                    help="scale of the sensor noise (quantization stays; default: %(default)s)")
    ap.add_argument("--unmodelled", type=float, default=1.0, metavar="X",
                    help="scale of effects outside Ke i = J theta'' + alpha theta' + beta d: "
                    "Stribeck breakaway, locking section, seals, track waviness, fault "
                    "signatures (end stops stay; default: %(default)s)")
    ap.add_argument("--ideal-sensors", action="store_true",
                    help="no noise, no ADC or encoder quantization (for checking the model)")
    add_physics_options(ap)
    ap.add_argument("--force", action="store_true",
                    help="replace an earlier indsim dataset in --out")
    ap.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    return ap


def config_from_args(args, argv) -> Config:
    base = dict(PRESETS[args.preset]) if args.preset else dict(DEFAULTS)
    operations = args.operations if args.operations is not None else base["operations"]
    if operations < 1:
        raise UsageError(f"--operations {operations}: expected at least 1")
    if args.mix is not None:
        mix = parse_mix(args.mix)
    else:
        mix = parse_mix(base["mix"])
        if args.faults is not None:
            names = [f.strip() for f in args.faults.split(",") if f.strip()]
            if not names:
                raise UsageError("--faults: expected a list such as roller,nut")
            fault_w = [w for c, w in mix.items() if c != "normal"]
            fw = fault_w[0] if fault_w else 1.0
            new = {"normal": mix.get("normal", 1.0)}
            for nm in names:
                if nm not in RATIOS:
                    raise UsageError(
                        f"--faults {args.faults!r}: unknown fault {nm!r}; known: {', '.join(RATIOS)}"
                    )
                if nm in new:
                    raise UsageError(f"--faults {args.faults!r}: {nm!r} given twice")
                new[nm] = fw
            mix = new
    mix = {c: w for c, w in mix.items() if w > 0}
    if args.doors < 1:
        raise UsageError(f"--doors {args.doors}: expected at least 1")
    for name in ("variation", "noise", "unmodelled"):
        val = getattr(args, name)
        if not (math.isfinite(val) and 0.0 <= val <= 10.0):
            raise UsageError(f"--{name} {val}: expected a scale between 0 and 10")
    if args.seed < 0 or args.fleet_seed < 0:
        raise UsageError("--seed and --fleet-seed must be >= 0")
    apply_physics_options(args)
    return Config(
        out=args.out,
        seed=args.seed,
        fleet_seed=args.fleet_seed,
        doors=args.doors,
        operations=operations,
        mix=mix,
        profiles=parse_profiles(args.profiles),
        severity=parse_severity(args.severity),
        sample_period_ns=parse_period(args.sample_period),
        labels=args.labels or base["labels"],
        variation=args.variation,
        noise=args.noise,
        unmodelled=args.unmodelled,
        ideal_sensors=args.ideal_sensors,
        preset=args.preset,
        argv=list(argv),
    )


def run_cli(ap, argv, make_config, gen, prog: str) -> int:
    """Parse argv, build the configuration and generate; exit status 2 on bad input."""
    args = ap.parse_args(argv)
    try:
        cfg = make_config(args, argv)
        gen(
            cfg,
            force=args.force,
            progress=(not args.quiet) and sys.stderr.isatty(),
            log=None if args.quiet else print,
        )
    except UsageError as e:
        ap.print_usage(sys.stderr)
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--fleet" in argv:  # the fleet history mode lives in fleet.py beside this file
        sys.modules.setdefault("indsim", sys.modules[__name__])
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import fleet

        return fleet.main([a for a in argv if a != "--fleet"])
    return run_cli(build_parser(), argv, config_from_args, generate, "indsim.py")


if __name__ == "__main__":
    sys.exit(main())

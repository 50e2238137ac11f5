"""indsim --fleet: the history of a fleet of doors, with indsim's own physics.

Trains x doors, each door operated a number of times a day over a number of days. Doors
differ from each other (a tight door has more viscous and more Coulomb friction), the
friction follows the temperature of the door mechanism (a Vogel viscosity law for alpha,
a linear law for beta), the mechanism temperature lags the ambient temperature, faults
start on some doors and grow over 20..60 operations until a maintenance event repairs
them, and healthy doors get routine maintenance and inspections. The strokes themselves
are simulated by indsim.simulate, exactly as in the rig mode.

README.md beside this file documents the model; ``indsim.py --fleet --help`` the options.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

import indsim as core

T_REF = 20.0  # degC: the rig's temperature; door parameters are given at T_REF
T0_VOGEL = -95.0  # degC: Vogel temperature of the lubricant (viscosity diverges there)
T_COLD = -10.0  # degC: --cold-alpha and --cold-beta are the rises from T_REF to T_COLD
RA_TEMPCO = 0.0039  # copper, 1/K (armature resistance follows the mechanism temperature)
SERVICE_HOURS = (5.0, 23.5)  # operations happen between these hours (UTC), uniform
GRID_MIN = 10.0  # minutes: step of the temperature series
DIR_CORR = 0.8  # correlation of a door's close and open deviations
ADJUST_SD = {"J": 0.01, "alpha": 0.03, "beta": 0.03}  # re-adjustment at maintenance
AMBIENT_SENSOR_SD = 0.2  # degC, the train's ambient sensor (then 0.1 degC resolution)
EVENTS_HEADER = "door_id,at,kind,note"


@dataclass
class FleetConfig:
    out: str
    seed: int
    fleet_seed: int
    trains: int
    doors_per_train: int
    days: int
    ops_per_day: int
    start: dt.datetime
    ambient: bool
    profiles: list
    sample_period_ns: int
    labels: str
    spread: dict  # log sd of J, alpha, beta between doors
    spread_corr: float  # correlation of a door's alpha and beta deviations
    temp: dict  # temperature model
    cold_alpha: float
    cold_beta: float
    fault_fraction: float
    fault_classes: list
    growth: tuple
    repair_after: tuple
    maintenance_fraction: float
    inspection_fraction: float
    variation: float
    noise: float
    unmodelled: float
    argv: list = field(default_factory=list)

    def core_config(self) -> core.Config:
        """The rig-mode configuration simulate() needs (sampling, noise, seeds)."""
        return core.Config(
            out=self.out, seed=self.seed, fleet_seed=self.fleet_seed,
            doors=self.trains * self.doors_per_train, operations=0, mix={}, profiles=self.profiles,
            severity=(0.0, 1.0), sample_period_ns=self.sample_period_ns, labels=self.labels,
            variation=self.variation, noise=self.noise, unmodelled=self.unmodelled,
            ideal_sensors=False, preset=None, argv=self.argv,
        )


# --------------------------------------------------------------------------------------
# Laws
# --------------------------------------------------------------------------------------
def vogel_b(cold_alpha: float) -> float:
    """Vogel constant B (K) such that alpha(T_COLD) / alpha(T_REF) = 1 + cold_alpha."""
    return math.log1p(cold_alpha) / (1.0 / (T_COLD - T0_VOGEL) - 1.0 / (T_REF - T0_VOGEL))


def alpha_factor(temp_c, b: float):
    """Viscous friction relative to T_REF: exp(B/(T - T0) - B/(T_REF - T0))."""
    t = np.maximum(np.asarray(temp_c, dtype=float), T0_VOGEL + 30.0)
    return np.exp(b / (t - T0_VOGEL) - b / (T_REF - T0_VOGEL))


def beta_factor(temp_c, cold_beta: float):
    """Coulomb friction relative to T_REF: linear, 1 + cold_beta at T_COLD."""
    c = cold_beta / (T_REF - T_COLD)
    return 1.0 + c * (T_REF - np.asarray(temp_c, dtype=float))


def temperature_series(cfg: FleetConfig, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(minutes since start, ambient degC, mechanism degC) on a GRID_MIN grid.

    ambient = mean + season*cos(2 pi (doy - peak_day)/365.25) + daily(hour) + weather,
    daily = swing*(cos(2 pi (h - 15)/24) + 0.3 cos(4 pi (h - 15)/24 + 0.6)) / 1.3 (a
    cold early morning, a warm afternoon), weather an Ornstein-Uhlenbeck process (sd,
    correlation time), clipped to the range. The mechanism temperature is a first-order
    lag of the ambient (time constant lag_min), started at the ambient 12 h earlier.
    """
    tp = cfg.temp
    warm = 12 * 60.0
    n = int(math.ceil((cfg.days * 1440.0 + warm) / GRID_MIN)) + 2
    minutes = -warm + GRID_MIN * np.arange(n)
    t0 = cfg.start
    doy0 = t0.timetuple().tm_yday - 1 + (t0.hour * 60 + t0.minute) / 1440.0
    day = doy0 + minutes / 1440.0
    hour = np.mod(t0.hour + t0.minute / 60.0 + minutes / 60.0, 24.0)
    season = tp["season"] * np.cos(2 * math.pi * (day - tp["peak_day"]) / 365.25)
    ph = 2 * math.pi * (hour - 15.0) / 24.0
    daily = tp["daily"] * (np.cos(ph) + 0.3 * np.cos(2 * ph + 0.6)) / 1.3
    a = math.exp(-GRID_MIN / (tp["weather_days"] * 1440.0))
    e = rng.standard_normal(n)
    w = np.empty(n)
    w[0] = tp["weather"] * e[0]
    s = tp["weather"] * math.sqrt(1.0 - a * a)
    for k in range(1, n):
        w[k] = a * w[k - 1] + s * e[k]
    amb = np.clip(tp["mean"] + season + daily + w, tp["lo"], tp["hi"])
    mech = np.empty(n)
    mech[0] = amb[0]
    b = math.exp(-GRID_MIN / tp["lag_min"]) if tp["lag_min"] > 0 else 0.0
    for k in range(1, n):
        mech[k] = b * mech[k - 1] + (1.0 - b) * amb[k]
    return minutes, amb, mech


# --------------------------------------------------------------------------------------
# Doors, faults, events, operations
# --------------------------------------------------------------------------------------
@dataclass
class FleetDoor:
    door: core.Door
    train: int
    profile: float
    tightness: float  # the common z of alpha and beta
    alpha_b: float  # this door's Vogel constant (lubricant batch, seals)
    fault: str | None = None
    onset: int = -1  # index of the door's first faulty operation
    growth: int = 0
    repair: int = -1  # index of the first operation after the repair
    events: list = field(default_factory=list)  # (op index after the event, kind, note)


def _pair(rng, sd, rho_dir, z_common=None, rho_common=0.0):
    """(close, open) log-normal factors; the door's z may share z_common."""
    z = rng.standard_normal(3)
    zd = z[0] if z_common is None else rho_common * z_common + math.sqrt(1 - rho_common**2) * z[0]
    a, b = math.sqrt(rho_dir), math.sqrt(1.0 - rho_dir)
    return math.exp(sd * (a * zd + b * z[1])), math.exp(sd * (a * zd + b * z[2]))


def make_doors(cfg: FleetConfig) -> list[FleetDoor]:
    rng = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0xF1EE7]))
    nominal = core.nominal_params()
    common_phase = float(rng.uniform(0, 2 * math.pi))
    b0 = vogel_b(cfg.cold_alpha)
    doors = []
    for t in range(cfg.trains):
        for k in range(cfg.doors_per_train):
            zt = float(rng.standard_normal())
            jc, jo = _pair(rng, cfg.spread["J"], DIR_CORR)
            ac, ao = _pair(rng, cfg.spread["alpha"], DIR_CORR, zt, cfg.spread_corr)
            bc, bo = _pair(rng, cfg.spread["beta"], DIR_CORR, zt, cfg.spread_corr)
            z = rng.standard_normal(4)
            sd = core.DOOR_SD
            door = core.Door(
                door_id=f"T{t + 1:02d}-D{k + 1}",
                travel=float(rng.uniform(*core.TRAVEL_RANGE)),
                kt=core.KT_NOM * math.exp(sd["Kt"] * z[0]),
                ra=core.RA_NOM * math.exp(sd["Ra"] * z[1]),
                la=core.LA_NOM * math.exp(sd["La"] * z[2]),
                params=tuple(p * m for p, m in zip(nominal, (jc, ac, bc, jo, ao, bo))),
                enc_phase=float(rng.uniform()),
                wave_phase=(common_phase,) + tuple(float(x) for x in rng.uniform(0, 2 * math.pi, 2)),
                roller_phase=float(rng.uniform(0, core.ROLLER_CIRC)),
                nut_phase=tuple(float(x) for x in rng.uniform(0, 2 * math.pi, 2)),
                obstruction_at=float(rng.uniform(0.15, 0.30)),
            )
            doors.append(FleetDoor(door, t, cfg.profiles[t % len(cfg.profiles)], zt,
                                   b0 * math.exp(0.1 * z[3])))
    return doors


def assign_faults_and_events(cfg: FleetConfig, doors: list[FleetDoor], n_ops: int) -> None:
    """Faulty doors (onset, growth, repair) and routine maintenance and inspections."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0xFA17]))
    n = len(doors)
    n_faulty = min(n, int(round(cfg.fault_fraction * n)))
    faulty = sorted(int(j) for j in rng.permutation(n)[:n_faulty])
    classes = [cfg.fault_classes[q % len(cfg.fault_classes)] for q in range(n_faulty)]
    classes = [classes[int(q)] for q in rng.permutation(n_faulty)] if n_faulty else []
    for j, cls in zip(faulty, classes):
        fd = doors[j]
        fd.fault = cls
        fd.growth = int(rng.integers(cfg.growth[0], cfg.growth[1] + 1))
        hold = int(rng.integers(cfg.repair_after[0], cfg.repair_after[1] + 1))
        lo = max(1, min(30, n_ops // 4))
        hi = max(lo, n_ops - fd.growth - hold - 10)
        fd.onset = int(rng.integers(lo, hi + 1))
        fd.repair = fd.onset + fd.growth - 1 + hold  # hold operations at full severity
        note = {"roller": "roller replaced", "nut": "drive nut replaced"}.get(cls, f"repaired ({cls})")
        kind = "replacement" if cls in ("roller", "nut") else "maintenance"
        fd.events.append((fd.repair, kind, note))
    for j, fd in enumerate(doors):
        if fd.fault is None and rng.uniform() < cfg.maintenance_fraction:
            at = int(rng.integers(int(0.3 * n_ops), max(int(0.3 * n_ops), int(0.8 * n_ops)) + 1))
            fd.events.append((at, "maintenance", "routine lubrication and adjustment"))
        if rng.uniform() < cfg.inspection_fraction:
            at = int(rng.integers(1, max(2, n_ops)))
            fd.events.append((at, "inspection", "visual inspection; no finding"))
        fd.events = sorted(e for e in fd.events if 0 < e[0] < n_ops)


def severity_of(fd: FleetDoor, k: int) -> float:
    """Fault severity of the door's k-th operation: linear growth, 0 after the repair."""
    if fd.fault is None or k < fd.onset or k >= fd.repair:
        return 0.0
    return min(1.0, (k - fd.onset + 1) / fd.growth)


def adjustments(events: list, rng) -> list[tuple[int, tuple]]:
    """(first operation index, cumulative J/alpha/beta factors) after each maintenance or
    replacement; inspections change nothing."""
    cur = (1.0,) * 6
    out = [(0, cur)]
    for at, kind, _ in events:
        if kind in ("maintenance", "replacement"):
            fj, fa, fb = (math.exp(ADJUST_SD[p] * float(rng.standard_normal())) for p in ("J", "alpha", "beta"))
            cur = tuple(c * f for c, f in zip(cur, (fj, fa, fb, fj, fa, fb)))
            out.append((at, cur))
    return out


def adjustment_at(adjust: list[tuple[int, tuple]], k: int) -> tuple:
    """The factors in force at the door's operation k."""
    return [f for at, f in adjust if at <= k][-1]


def rfc3339(t: dt.datetime) -> str:
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def plan_fleet(cfg: FleetConfig, doors: list[FleetDoor]):
    """Operations of every door in global time order, with their true parameters."""
    n_ops = cfg.days * cfg.ops_per_day
    assign_faults_and_events(cfg, doors, n_ops)
    rng_t = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0x7E3]))
    minutes, amb, mech = temperature_series(cfg, rng_t)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0x71]))
    lo, hi = SERVICE_HOURS
    rows = []  # (seconds since start, door index, door op index)
    secs_of = []
    for j in range(len(doors)):
        s = []
        for day in range(cfg.days):
            h = np.sort(rng.uniform(lo, hi, cfg.ops_per_day))
            s.extend(int(day * 86400 + math.floor(x * 3600.0)) for x in h)
        s = sorted(s)
        for k in range(1, len(s)):  # at least 30 s between a door's operations
            s[k] = max(s[k], s[k - 1] + 30)
        secs_of.append(s)
        rows.extend((sec, j, k) for k, sec in enumerate(s))
    rows.sort()
    op_sd = {k: v * cfg.variation for k, v in core.OP_SD.items()}
    ops = []
    extra = []
    rng_a = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0xAD7]))
    adjust = [adjustments(fd.events, rng_a) for fd in doors]
    sensor = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0x5E5]))
    noise_amb = sensor.standard_normal(len(rows)) * AMBIENT_SENSOR_SD
    for gk, (sec, j, k) in enumerate(rows):
        fd = doors[j]
        mins = sec / 60.0
        t_amb = float(np.interp(mins, minutes, amb))
        t_mech = float(np.interp(mins, minutes, mech))
        adj = adjustment_at(adjust[j], k)
        sev = severity_of(fd, k)
        label = fd.fault if sev > 0 else "normal"
        op = core.Operation(gk + 1, fd.door, fd.profile, label, sev, index=gk)
        r = np.random.default_rng(np.random.SeedSequence([cfg.seed, 2, gk]))
        f = core._dir_factors(r, op_sd, core.DIR_CORR_OP)
        z = r.standard_normal(2)
        fa = float(alpha_factor(t_mech, fd.alpha_b))
        fb = float(beta_factor(t_mech, cfg.cold_beta))
        temp = (1.0, fa, fb, 1.0, fa, fb)
        ratios = core.RATIOS.get(label, (1.0,) * 6)
        op.params = tuple(
            p * a * tm * m * (1.0 + sev * (q - 1.0))
            for p, a, tm, m, q in zip(fd.door.params, adj, temp, f, ratios)
        )
        op.ra = fd.door.ra * (1.0 + RA_TEMPCO * (t_mech - T_REF)) * math.exp(op_sd["Ra"] * z[0])
        op.vbus = core.V_BUS * math.exp(op_sd["Vbus"] * z[1])
        op.lube_phase = tuple(float(x) for x in r.uniform(0, 2 * math.pi, 3))
        ops.append(op)
        ambient = round(min(max(t_amb + float(noise_amb[gk]), cfg.temp["lo"]), cfg.temp["hi"]), 1) + 0.0
        extra.append({
            "started_at": rfc3339(cfg.start + dt.timedelta(seconds=sec)),
            "ambient_c": f"{ambient:.1f}".replace("-0.0", "0.0"),
            "mech_c": t_mech, "door_op": k, "train": fd.train,
        })
    events = []
    for j, fd in enumerate(doors):
        s = secs_of[j]
        for at, kind, note in fd.events:
            mid = (s[at - 1] + s[at]) // 2
            events.append((mid, fd.door.door_id, kind, note))
    events.sort()
    events = [(fd_id, rfc3339(cfg.start + dt.timedelta(seconds=sec)), kind, note)
              for sec, fd_id, kind, note in events]
    return ops, extra, events, (minutes, amb, mech)


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------
def generate(cfg: FleetConfig, force: bool = False, progress: bool = False, log=print) -> dict:
    t0 = time.perf_counter()
    core.prepare_out(cfg.out, force)
    ccfg = cfg.core_config()
    doors = make_doors(cfg)
    ops, extra, events, temps = plan_fleet(cfg, doors)
    specs = core.stroke_specs(ops, ccfg)
    paths, nbytes, samples = core.simulate_and_write(ccfg, specs, progress)
    cols = ("started_at", "ambient_c") if cfg.ambient else ("started_at",)
    man = [core.MANIFEST_HEADER + "," + ",".join(cols)]
    tru = [core.TRUTH_HEADER]
    ans = [core.ANSWERS_HEADER]
    for s, sp in enumerate(specs):
        op = sp["op"]
        ex = extra[op.op_id - 1]
        label = op.label if cfg.labels == "shown" else ""
        tail = ",".join(ex[c] for c in cols)
        man.append(f"{op.op_id},{op.door.door_id},{sp['dir']},{core._fmt(op.profile)},{label},{paths[s]},{tail}")
        tru.append(f"{op.op_id},{sp['dir']},{core._fmt(sp['J'])},{core._fmt(sp['alpha'])},"
                   f"{core._fmt(sp['beta'])},{core._fmt(sp['kt'])}")
    for op in ops:
        ans.append(f"{op.op_id},{op.label},{core._fmt(op.severity)}")
    ev = [EVENTS_HEADER] + [",".join(e) for e in events]
    for name, lines in (("manifest.csv", man), ("truth.csv", tru), ("answers.csv", ans), ("events.csv", ev)):
        with open(os.path.join(cfg.out, name), "w", encoding="ascii", newline="\n") as f:
            f.write("\n".join(lines) + "\n")
    ts = cfg.sample_period_ns * 1e-9
    source = (f"indsim {core.VERSION} fleet seed={cfg.seed} fleet_seed={cfg.fleet_seed} "
              f"trains={cfg.trains} doors_per_train={cfg.doors_per_train} days={cfg.days} "
              f"ops_per_day={cfg.ops_per_day} sample_period_s={core._fmt(ts)}")
    with open(os.path.join(cfg.out, "dataset.toml"), "w", encoding="ascii", newline="\n") as f:
        f.write(f"torque_constant = {core._fmt(core.KT_NOM)}\n")
        f.write(f"source = {json.dumps(source)}\n")
    meta = {
        "generator": f"indsim {core.VERSION} --fleet",
        "options": core._options_without_out(cfg.argv),
        "seed": cfg.seed, "fleet_seed": cfg.fleet_seed, "start": rfc3339(cfg.start),
        "sample_period_s": ts, "ambient_column": cfg.ambient,
        "spread_log_sd": cfg.spread, "spread_corr_alpha_beta": cfg.spread_corr,
        "temperature": cfg.temp, "t_ref_c": T_REF, "vogel_t0_c": T0_VOGEL,
        "cold_alpha": cfg.cold_alpha, "cold_beta": cfg.cold_beta,
        "beta_per_kelvin": cfg.cold_beta / (T_REF - T_COLD),
        "nominal_healthy_at_t_ref": dict(zip(core.NAMES, core.nominal_params())),
        "doors": [{
            "door_id": fd.door.door_id, "train": fd.train + 1, "profile_s": fd.profile,
            "tightness_z": fd.tightness, "vogel_b_k": fd.alpha_b,
            "healthy_at_t_ref": dict(zip(core.NAMES, fd.door.params)),
            "Kt": fd.door.kt, "Ra": fd.door.ra, "La": fd.door.la, "travel_m": fd.door.travel,
            "fault": fd.fault, "onset_op": fd.onset if fd.fault else None,
            "growth_ops": fd.growth if fd.fault else None, "repair_op": fd.repair if fd.fault else None,
        } for fd in doors],
        "operations": [{
            "operation_id": op.op_id, "door_id": op.door.door_id, "door_op": ex["door_op"],
            "started_at": ex["started_at"], "ambient_c": float(ex["ambient_c"]),
            "mechanism_c": ex["mech_c"], "label": op.label, "severity": op.severity,
            "params": dict(zip(core.NAMES, op.params)),
        } for op, ex in zip(ops, extra)],
    }
    with open(os.path.join(cfg.out, "indsim.json"), "w", encoding="ascii", newline="\n") as f:
        json.dump(meta, f, indent=1, sort_keys=True)
        f.write("\n")
    core.write_physics(cfg.out)
    amb = [float(e["ambient_c"]) for e in extra]
    summary = {
        "operations": len(ops), "strokes": len(specs), "bytes": nbytes, "samples": samples,
        "seconds": time.perf_counter() - t0, "events": len(events),
        "faulty": {fd.door.door_id: fd.fault for fd in doors if fd.fault},
        "ambient": (min(amb), max(amb)) if amb else (0.0, 0.0),
    }
    if log is not None:
        log(f"indsim --fleet: wrote {len(ops)} operations ({len(specs)} strokes, "
            f"{nbytes / 1e6:.1f} MB of stroke CSV) of {len(doors)} doors to {cfg.out} in "
            f"{summary['seconds']:.1f} s")
        log(f"  {rfc3339(cfg.start)} + {cfg.days} days, {cfg.ops_per_day} operations per door "
            f"per day; ambient {summary['ambient'][0]:.1f} .. {summary['ambient'][1]:.1f} degC"
            + ("" if cfg.ambient else " (not written: --no-ambient)"))
        faulty = ", ".join(f"{k} {v}" for k, v in summary["faulty"].items()) or "none"
        log(f"  faulty doors: {faulty}; {len(events)} events in events.csv")
        log("  files: manifest.csv (+ " + ", ".join(cols) + "), truth.csv, answers.csv, "
            "events.csv, dataset.toml, indsim.json, strokes/*.csv")
    return summary


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
def _range(text: str, name: str, integer: bool, lo: float, hi: float) -> tuple:
    parts = text.split(":")
    try:
        vals = [int(p) if integer else float(p) for p in parts]
    except ValueError:
        raise core.UsageError(f"{name} {text!r}: expected LO:HI") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not (lo <= vals[0] <= vals[1] <= hi):
        raise core.UsageError(f"{name} {text!r}: expected LO:HI with {lo:g} <= LO <= HI <= {hi:g}")
    return tuple(vals)


def parse_start(text: str) -> dt.datetime:
    try:
        t = dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise core.UsageError(f"--start {text!r}: expected RFC 3339, e.g. 2026-01-05T00:00:00Z") from None
    if t.tzinfo is None:
        raise core.UsageError(f"--start {text!r}: give a time zone (Z for UTC)")
    return t.astimezone(dt.timezone.utc).replace(tzinfo=None, microsecond=0)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="indsim.py --fleet",
        description="Simulate the history of a fleet of doors (indsim's own physics): door "
        "spread, temperature-dependent friction, growing faults, maintenance events. Writes "
        "a dataset with started_at and ambient_c in manifest.csv, plus events.csv.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    a = ap.add_argument
    a("--out", required=True, metavar="DIR", help="output folder (new or empty)")
    a("--seed", type=int, required=True, metavar="S", help="seed of operation times, op-to-op variation, noise")
    a("--fleet-seed", type=int, default=7, metavar="S", help="seed of doors, faults, events, temperature")
    a("--trains", type=int, default=2, metavar="N")
    a("--doors-per-train", type=int, default=4, metavar="N")
    a("--days", type=int, default=14, metavar="N")
    a("--ops-per-day", type=int, default=8, metavar="N", help="operations per door per day")
    a("--start", default="2026-01-05T00:00:00Z", metavar="TIME", help="start of the history (RFC 3339)")
    a("--no-ambient", action="store_true", help="omit the ambient_c column (the physics keeps temperature)")
    a("--profiles", default="2.5,3.0,3.5,4.0", metavar="LIST", help="EDCU settings, one per train (cycled)")
    a("--sample-period", default="1ms", metavar="T")
    a("--labels", choices=("shown", "hidden"), default="hidden", help="labels in manifest.csv")
    a("--spread-j", type=float, default=0.05, metavar="SD", help="door-to-door log sd of J")
    a("--spread-alpha", type=float, default=0.20, metavar="SD", help="door-to-door log sd of alpha")
    a("--spread-beta", type=float, default=0.20, metavar="SD", help="door-to-door log sd of beta")
    a("--spread-corr", type=float, default=0.6, metavar="R", help="correlation of a door's alpha and beta")
    a("--temp-mean", type=float, default=10.0, metavar="C", help="yearly mean ambient, degC")
    a("--temp-season", type=float, default=12.0, metavar="C", help="seasonal amplitude, degC")
    a("--temp-peak-day", type=float, default=200.0, metavar="D", help="warmest day of the year (0 = 1 Jan)")
    a("--temp-daily", type=float, default=5.0, metavar="C", help="daily swing amplitude, degC")
    a("--temp-weather", type=float, default=3.0, metavar="C", help="sd of the weather term, degC")
    a("--temp-weather-days", type=float, default=3.0, metavar="D", help="correlation time of the weather")
    a("--temp-lag-min", type=float, default=45.0, metavar="M", help="mechanism temperature lag, minutes")
    a("--temp-range", default="-10:30", metavar="LO:HI", help="ambient clipped to this range, degC")
    a("--cold-alpha", type=float, default=0.40, metavar="X", help="alpha rise from +20 to -10 degC (Vogel law)")
    a("--cold-beta", type=float, default=0.045, metavar="X", help="beta rise from +20 to -10 degC (linear)")
    a("--fault-fraction", type=float, default=0.5, metavar="F", help="share of doors that develop a fault")
    a("--fault-classes", default="roller,nut", metavar="LIST", help="classes given to faulty doors in turn")
    a("--growth", default="20:60", metavar="LO:HI", help="operations from onset to full severity")
    a("--repair-after", default="5:20", metavar="LO:HI", help="operations at full severity before the repair")
    a("--maintenance-fraction", type=float, default=0.25, metavar="F", help="healthy doors with routine maintenance")
    a("--inspection-fraction", type=float, default=0.25, metavar="F", help="doors with an inspection")
    a("--variation", type=float, default=1.0, metavar="X", help="scale of operation-to-operation variation")
    a("--noise", type=float, default=1.0, metavar="X")
    a("--unmodelled", type=float, default=1.0, metavar="X")
    core.add_physics_options(ap)
    a("--force", action="store_true")
    a("--quiet", action="store_true")
    return ap


def config_from_args(args, argv) -> FleetConfig:
    for name in ("trains", "doors_per_train", "days", "ops_per_day"):
        if getattr(args, name) < 1:
            raise core.UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: expected at least 1")
    if args.days * args.ops_per_day < 2:
        raise core.UsageError("--days x --ops-per-day: expected at least 2 operations per door")
    for name in ("spread_j", "spread_alpha", "spread_beta"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise core.UsageError(f"--{name.replace('_', '-')}: expected a log sd in 0..1")
    if not -1.0 <= args.spread_corr <= 1.0:
        raise core.UsageError("--spread-corr: expected -1..1")
    for name in ("fault_fraction", "maintenance_fraction", "inspection_fraction"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise core.UsageError(f"--{name.replace('_', '-')}: expected 0..1")
    for name in ("temp_daily", "temp_weather", "temp_season", "temp_lag_min"):
        if not (math.isfinite(getattr(args, name)) and getattr(args, name) >= 0):
            raise core.UsageError(f"--{name.replace('_', '-')}: expected a number >= 0")
    if args.temp_weather_days <= 0:
        raise core.UsageError("--temp-weather-days: expected > 0")
    if not (-0.9 < args.cold_alpha < 10 and -0.9 < args.cold_beta < 10):
        raise core.UsageError("--cold-alpha/--cold-beta: expected a relative rise in -0.9..10")
    classes = [c.strip() for c in args.fault_classes.split(",") if c.strip()]
    if not classes or any(c not in core.RATIOS for c in classes):
        raise core.UsageError(f"--fault-classes {args.fault_classes!r}: expected some of {', '.join(core.RATIOS)}")
    lo, hi = _range(args.temp_range, "--temp-range", False, -60.0, 60.0)
    for name in ("variation", "noise", "unmodelled"):
        if not 0.0 <= getattr(args, name) <= 10.0:
            raise core.UsageError(f"--{name}: expected a scale between 0 and 10")
    if args.seed < 0 or args.fleet_seed < 0:
        raise core.UsageError("--seed and --fleet-seed must be >= 0")
    core.apply_physics_options(args)
    return FleetConfig(
        out=args.out, seed=args.seed, fleet_seed=args.fleet_seed, trains=args.trains,
        doors_per_train=args.doors_per_train, days=args.days, ops_per_day=args.ops_per_day,
        start=parse_start(args.start), ambient=not args.no_ambient,
        profiles=core.parse_profiles(args.profiles), sample_period_ns=core.parse_period(args.sample_period),
        labels=args.labels,
        spread={"J": args.spread_j, "alpha": args.spread_alpha, "beta": args.spread_beta},
        spread_corr=args.spread_corr,
        temp={"mean": args.temp_mean, "season": args.temp_season, "peak_day": args.temp_peak_day,
              "daily": args.temp_daily, "weather": args.temp_weather,
              "weather_days": args.temp_weather_days, "lag_min": args.temp_lag_min, "lo": lo, "hi": hi},
        cold_alpha=args.cold_alpha, cold_beta=args.cold_beta,
        fault_fraction=args.fault_fraction, fault_classes=classes,
        growth=_range(args.growth, "--growth", True, 1, 100000),
        repair_after=_range(args.repair_after, "--repair-after", True, 1, 100000),
        maintenance_fraction=args.maintenance_fraction, inspection_fraction=args.inspection_fraction,
        variation=args.variation, noise=args.noise, unmodelled=args.unmodelled,
        argv=["--fleet", *argv],
    )


def main(argv) -> int:
    return core.run_cli(build_parser(), argv, config_from_args, generate, "indsim.py --fleet")

#!/usr/bin/env python3
"""Physics variants of indsim (issue 14): one draw from a family of door physics.

``draw(seed)`` returns a JSON-able dict of the variant's parameters; ``apply(p)`` sets
indsim's module-level design constants from it (before any simulation). indsim.py
``--variant SEED`` and ``--physics FILE.json`` use them and write the dict to
``physics.json`` in the dataset. ``python tools/indsim/physics.py SEED`` prints a draw.

The family (RANGES below; all uniform, "log" = log-uniform):
- motor constants Kt, Ra, La each x0.7..1.3 of indsim's;
- controller: cascade (speed PI -> current PI) or no current loop (speed PI -> voltage
  through Ra); each loop gain and the observer bandwidth x0.5..1.5; anti-windup by
  back-calculation or by conditional integration (clamping);
- speed profile: jerk-limited S-curve (jerk share 0.15..0.5) or trapezoid (no jerk
  limit); acceleration share 0.2..0.4; creep distance and speed x0.5..1.5;
- encoder 256..4096 counts per motor revolution (from a list of real resolutions);
- sensor noise x0.5..3 (log);
- friction: indsim's Karnopp law or a smooth tanh law; Stribeck breakaway 0..0.6 of
  beta over a Stribeck speed 0.3..3 rad/s; the three track-waviness terms with other
  wavelengths (x0.5..2) and amplitudes (x0.5..2);
- fault signatures: roller diameter 30..50 mm, flat spot 3..12 mm wide, bump x0.7..1.3;
  nut ripple at the 1st or 2nd harmonic of the spindle revolution, its second term at
  the 2nd..4th (above the first) with 10..60 % of the amplitude.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

FAMILY_VERSION = 1
ENCODERS = (256, 360, 500, 512, 1000, 1024, 2000, 2048, 2500, 4000, 4096)
RANGES = {
    "kt_scale": (0.7, 1.3), "ra_scale": (0.7, 1.3), "la_scale": (0.7, 1.3),
    "gain_scale": (0.5, 1.5),  # each of kx, kpu, kiu, kpi, kii, kaw, observer bandwidth
    "jerk_fraction": (0.15, 0.5), "acc_fraction": (0.2, 0.4),
    "creep_scale": (0.5, 1.5),  # each creep distance and speed
    "encoder_cpr": (256, 4096), "noise_scale": (0.5, 3.0),
    "stribeck": (0.0, 0.6), "stribeck_speed": (0.3, 3.0), "tanh_speed": (0.05, 0.5),
    "wave_scale": (0.5, 2.0),  # wavelength and amplitude of each waviness term
    "roller_diameter_m": (0.030, 0.050), "roller_width_m": (0.003, 0.012),
    "roller_bump_scale": (0.7, 1.3), "nut_h2_fraction": (0.1, 0.6),
}
GAIN_KEYS = ("kx", "kpu", "kiu", "kpi", "kii", "kaw", "observer")


def draw(seed: int) -> dict:
    """One physics variant, deterministic from the seed."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x9E7]))

    def u(name):
        lo, hi = RANGES[name]
        return float(rng.uniform(lo, hi))

    def logu(name):
        lo, hi = RANGES[name]
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    p = {"family": FAMILY_VERSION, "variant": int(seed)}
    p["kt_scale"], p["ra_scale"], p["la_scale"] = u("kt_scale"), u("ra_scale"), u("la_scale")
    p["control"] = "cascade" if rng.uniform() < 0.5 else "voltage"
    p["antiwindup"] = "backcalc" if rng.uniform() < 0.5 else "clamp"
    p["gains"] = {k: u("gain_scale") for k in GAIN_KEYS}
    p["profile"] = "scurve" if rng.uniform() < 0.5 else "trapezoid"
    p["jerk_fraction"] = u("jerk_fraction") if p["profile"] == "scurve" else 0.0
    p["acc_fraction"] = u("acc_fraction")
    p["creep"] = {d: {"distance_scale": u("creep_scale"), "speed_scale": u("creep_scale")}
                  for d in ("open", "close")}
    p["encoder_cpr"] = int(ENCODERS[int(rng.integers(len(ENCODERS)))])
    p["noise_scale"] = logu("noise_scale")
    p["friction"] = "karnopp" if rng.uniform() < 0.5 else "tanh"
    p["tanh_speed"] = u("tanh_speed")
    p["stribeck"] = u("stribeck")
    p["stribeck_speed"] = logu("stribeck_speed")
    p["wave"] = [{"amplitude_scale": logu("wave_scale"), "wavelength_scale": logu("wave_scale")}
                 for _ in range(3)]
    p["roller_diameter_m"] = u("roller_diameter_m")
    p["roller_width_m"] = u("roller_width_m")
    p["roller_bump_scale"] = u("roller_bump_scale")
    h1 = int(rng.integers(1, 3))
    p["nut_harmonics"] = [h1, h1 + int(rng.integers(1, 4 - h1 + 1))]
    p["nut_h2_fraction"] = u("nut_h2_fraction")
    return p


def check(p: dict) -> list[str]:
    """Problems with a variant dict (empty when it is within the family)."""
    bad = []

    def within(name, value):
        lo, hi = RANGES[name]
        if not (isinstance(value, (int, float)) and lo <= value <= hi):
            bad.append(f"{name} = {value!r} outside {lo}..{hi}")

    for name in ("kt_scale", "ra_scale", "la_scale", "acc_fraction", "noise_scale", "stribeck",
                 "stribeck_speed", "tanh_speed", "roller_diameter_m", "roller_width_m",
                 "roller_bump_scale", "nut_h2_fraction"):
        if name not in p:
            bad.append(f"{name} missing")
        else:
            within(name, p[name])
    for k in GAIN_KEYS:
        within("gain_scale", p.get("gains", {}).get(k))
    for d in ("open", "close"):
        c = p.get("creep", {}).get(d, {})
        within("creep_scale", c.get("distance_scale"))
        within("creep_scale", c.get("speed_scale"))
    for w in p.get("wave", [None] * 3) if len(p.get("wave", [])) == 3 else [None] * 3:
        within("wave_scale", (w or {}).get("amplitude_scale"))
        within("wave_scale", (w or {}).get("wavelength_scale"))
    if p.get("encoder_cpr") not in ENCODERS:
        bad.append(f"encoder_cpr = {p.get('encoder_cpr')!r}: expected one of {ENCODERS}")
    for name, allowed in (("control", ("cascade", "voltage")), ("antiwindup", ("backcalc", "clamp")),
                          ("profile", ("scurve", "trapezoid")), ("friction", ("karnopp", "tanh"))):
        if p.get(name) not in allowed:
            bad.append(f"{name} = {p.get(name)!r}: expected one of {allowed}")
    if p.get("profile") == "scurve":
        within("jerk_fraction", p.get("jerk_fraction"))
    h = p.get("nut_harmonics")
    if not (isinstance(h, list) and len(h) == 2 and h[0] in (1, 2) and h[0] < h[1] <= 4):
        bad.append(f"nut_harmonics = {h!r}: expected [h1, h2] with h1 in 1..2, h1 < h2 <= 4")
    return bad


def apply(core, p: dict) -> None:
    """Set indsim's design constants (module `core`) from the variant p."""
    bad = check(p)
    if bad:
        raise core.UsageError("physics variant: " + "; ".join(bad))
    base = getattr(core, "_PHYSICS_BASE", None)
    if base is None:  # remember the defaults once, so that apply() can be called again
        names = ("KT_NOM", "RA_NOM", "LA_NOM", "W_CURRENT", "W_SPEED", "W_OBS", "JERK_FRACTION",
                 "ACC_FRACTION", "CREEP", "ENCODER_CPR", "SIGMA_I", "SIGMA_V", "STRIBECK",
                 "U_STRIBECK", "WAVE", "ROLLER_BUMP", "ROLLER_CIRC", "ROLLER_WIDTH", "NUT_H2")
        base = core._PHYSICS_BASE = {n: getattr(core, n) for n in names}
    core.KT_NOM = base["KT_NOM"] * p["kt_scale"]
    core.RA_NOM = base["RA_NOM"] * p["ra_scale"]
    core.LA_NOM = base["LA_NOM"] * p["la_scale"]
    core.CONTROL, core.ANTIWINDUP, core.FRICTION = p["control"], p["antiwindup"], p["friction"]
    core.W_OBS = base["W_OBS"] * p["gains"]["observer"]
    g = core.controller_gains()
    for k in GAIN_KEYS[:-1]:
        g[k] *= p["gains"][k]
    core.GAINS = g
    core.JERK_FRACTION = p["jerk_fraction"] if p["profile"] == "scurve" else 1e-9
    core.ACC_FRACTION = p["acc_fraction"]
    core.CREEP = {d: (dist * p["creep"][d]["distance_scale"], speed * p["creep"][d]["speed_scale"])
                  for d, (dist, speed) in base["CREEP"].items()}
    core.ENCODER_CPR = p["encoder_cpr"]
    core.ENC_Q = 2.0 * math.pi / p["encoder_cpr"]
    core.SIGMA_I = base["SIGMA_I"] * p["noise_scale"]
    core.SIGMA_V = base["SIGMA_V"] * p["noise_scale"]
    core.STRIBECK, core.U_STRIBECK, core.TANH_SPEED = p["stribeck"], p["stribeck_speed"], p["tanh_speed"]
    core.WAVE = tuple((a * w["amplitude_scale"], lam * w["wavelength_scale"])
                      for (a, lam), w in zip(base["WAVE"], p["wave"]))
    core.ROLLER_CIRC = math.pi * p["roller_diameter_m"]
    core.ROLLER_WIDTH = p["roller_width_m"]
    core.ROLLER_BUMP = base["ROLLER_BUMP"] * p["roller_bump_scale"]
    core.NUT_HARMONICS = tuple(float(h) for h in p["nut_harmonics"])
    core.NUT_H2 = p["nut_h2_fraction"]
    core.PHYSICS = p


def reset(core) -> None:
    """Undo apply(): indsim's own design constants again."""
    base = getattr(core, "_PHYSICS_BASE", None)
    if base is None:
        return
    for name, value in base.items():
        setattr(core, name, value)
    core.ENC_Q = 2.0 * math.pi / core.ENCODER_CPR
    core.CONTROL, core.ANTIWINDUP, core.FRICTION = "cascade", "backcalc", "karnopp"
    core.TANH_SPEED, core.NUT_HARMONICS, core.PHYSICS = 0.2, (1.0, 2.0), None
    core.GAINS = core.controller_gains()


def load(path: str, core) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            p = json.load(f)
    except (OSError, ValueError) as e:
        raise core.UsageError(f"--physics {path}: {e}") from None
    if not isinstance(p, dict):
        raise core.UsageError(f"--physics {path}: expected a JSON object (as physics.json)")
    return p


def main(argv) -> int:
    if len(argv) != 1 or not argv[0].isdigit():
        print("usage: physics.py SEED   (prints the drawn physics variant as JSON)", file=sys.stderr)
        return 2
    json.dump(draw(int(argv[0])), sys.stdout, indent=1, sort_keys=True)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

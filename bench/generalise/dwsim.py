#!/usr/bin/env python3
"""Physics variants of doorwatch's own simulator for the generalisation benchmark (issue 14).

`variant(seed)` draws one variant (seeded, numpy's default_rng) as a `doorwatch simulate
--config` TOML: motor constants (torque constant, resistance ±30 %, inductance ×0.5–2),
controller (speed and current loop bandwidths and the position gain ×0.5–1.5, torque
feed-forward on or off), speed profile (acceleration and deceleration fractions, creep
distance and speed), encoder (256–1024 lines, ×4 counts: 1024–4096 counts per spindle
revolution), noise (current and voltage ×0.5–3), friction (breakaway ratio 1–1.6,
healthy ripple of other wavelengths and amplitude), fault signatures (the roller's
diameter and flat-spot width and bump, the nut's ripple torque). The Table 2 parameter
shifts of the faults stay those of the paper (the classes' identity); their signatures'
shapes move.

`simulate(doorwatch, out, seed, args)` writes one dataset of the variant with the
protocol's options given in indsim's terms (generalise.FULL), mapped to `doorwatch
simulate`; `physics.json` beside it records the draw in the keys figures.py reads.

    python bench/generalise/dwsim.py SEED      # prints the variant's TOML
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

LINES = (256, 360, 500, 512, 1000, 1024)
NOMINAL = {"kt": 0.055, "ra": 0.5, "la": 0.001, "speed_bw": 20.0, "current_bw": 1500.0,
           "kp": 8.0, "i_noise": 0.02, "v_noise": 0.05, "bump": 0.3, "nut": 0.1}


def variant(seed: int) -> tuple[str, dict]:
    """The TOML of variant `seed` and the record of its draw."""
    r = np.random.default_rng(1_000_003 * seed + 14)
    u = lambda lo, hi: float(r.uniform(lo, hi))  # noqa: E731
    kt = u(0.7, 1.3)
    noise = u(0.5, 3.0)
    ff = bool(r.integers(0, 2))
    lines = int(r.choice(LINES))
    diameter = u(0.03, 0.06)
    width = u(0.08, 0.3)
    stiction = u(1.0, 1.6)
    wl = [u(0.05, 0.12), u(0.02, 0.045)]
    accel = u(0.15, 0.35)
    toml = f"""# doorwatch simulator, physics variant {seed} (bench/generalise/dwsim.py)
[door]
stiction_ratio = {stiction:.4f}
roller_diameter_m = {diameter:.5f}

[motor]
torque_constant_nm_per_a = {NOMINAL['kt'] * kt:.6f}
resistance_ohm = {NOMINAL['ra'] * u(0.7, 1.3):.5f}
inductance_h = {NOMINAL['la'] * u(0.5, 2.0):.7f}

[edcu]
accel_fraction = {accel:.4f}
decel_fraction = {u(0.15, 0.35):.4f}
creep_distance_m = {u(0.008, 0.03):.5f}
creep_speed_mps = {u(0.025, 0.06):.5f}
position_gain_per_s = {NOMINAL['kp'] * u(0.5, 1.5):.4f}
speed_bandwidth_rad_s = {NOMINAL['speed_bw'] * u(0.5, 1.5):.4f}
current_bandwidth_rad_s = {NOMINAL['current_bw'] * u(0.5, 1.5):.3f}
feedforward = {'true' if ff else 'false'}

[sensors]
encoder_lines = {lines}
current_noise_a = {NOMINAL['i_noise'] * noise:.6f}
voltage_noise_v = {NOMINAL['v_noise'] * noise:.6f}

[variation]
ripple_fraction = {u(0.005, 0.02):.5f}
ripple_wavelengths_m = [{wl[0]:.5f}, {wl[1]:.5f}]

[faults.roller]
bump_torque_nm = {NOMINAL['bump'] * u(0.6, 1.4):.5f}
bump_width = {width:.5f}

[faults.nut]
ripple_torque_nm = {NOMINAL['nut'] * u(0.6, 1.4):.5f}
"""
    # In the keys of indsim's physics.json that figures.py reads.
    phys = {"simulator": "doorwatch", "control": "pi+ff" if ff else "pi",
            "antiwindup": "clamp", "profile": f"trapezoid {accel:.2f}", "friction": "coulomb",
            "encoder_cpr": 4 * lines, "kt_scale": kt, "noise_scale": noise,
            "stribeck": stiction, "roller_width_m": width * np.pi * diameter, "nut_harmonics": [1]}
    return toml, phys


def _value(args: list[str], flag: str) -> str | None:
    return args[args.index(flag) + 1] if flag in args else None


def simulate_args(args: list[str]) -> list[str]:
    """`doorwatch simulate` options for the protocol's indsim options `args`."""
    preset, n = _value(args, "--preset"), _value(args, "--operations")
    out = ["--seed", _value(args, "--seed") or "1"]
    sev = (_value(args, "--severity") or "").replace(":", "..")
    if preset == "train":  # 100 healthy + 5 per fault and setting, 50-100 %
        share = int(n) if n else 140
        out += ["-n", str(share), "--mix", "normal=5,roller=1,nut=1", "--severity", sev or "0.5..1"]
    elif preset == "test":  # 50 per class and setting
        out += ["-n", n or "600", "--severity", sev or "0.5..1"]
    elif "--faults" in args:  # untrained faults, equal shares with normal
        faults = _value(args, "--faults").replace("motor_wear", "motor")
        out += ["-n", n, "--faults", faults]
    else:  # the estimation sets: healthy J, alpha, beta ±50 %
        out += ["-n", n, "--mix", _value(args, "--mix"), "--severity", sev or "0..1",
                "--spread", "0.5", "--sample-period", _value(args, "--sample-period") or "1ms"]
    if "--profiles" in args:
        out += ["--profiles", _value(args, "--profiles")]
    return out


def simulate(doorwatch: str, out: str, seed: int, args: list[str]) -> None:
    """Writes the dataset `out` of variant `seed` (replaced if there) and its physics.json."""
    toml, phys = variant(seed)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    cfg = out.rstrip("/") + ".variant.toml"
    with open(cfg, "w") as f:
        f.write(toml)
    if os.path.isdir(out):
        subprocess.run(["rm", "-rf", out], check=True)
    cmd = [doorwatch, "simulate", "--out", out, "--config", cfg, *simulate_args(args)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {r.returncode}:\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "physics.json"), "w") as f:
        json.dump(phys, f, indent=1)
    with open(os.path.join(out, "dwsim.json"), "w") as f:
        json.dump({"options": args}, f)


if __name__ == "__main__":
    print(variant(int(sys.argv[1]) if len(sys.argv) > 1 else 1)[0], end="")

"""Calibrate twins of synthetic kits end to end and tabulate true against recovered parameters.

For each kit below: ``softtripod emulate --plant reduced --kit KIT.toml`` (a kit whose E, damping,
servo lag and capture frame depart from the defaults), ``softtripod robot robot/kit.toml
--excite`` (the calibration log), two held-out logs (the excitation at 1.5 times the amplitudes,
8 s; the robot file's closed-loop run, 6 s), then ``softtripod calibrate LOG --out twin.toml
--validate HELDOUT CLOSED``; all as
subprocesses on fixed loopback ports, as a user runs them. Prints one table row per parameter.

    python benchmarks/bench_synthetic_kits.py [--out DIR] [--kits a,b]

About 5 minutes per kit on a loaded 2-core machine (the fit takes most of it).
"""

from __future__ import annotations

import argparse
import json
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_SCRIPT = Path(sys.executable).with_name("softtripod")
CLI = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "softtripod.cli.main"]

KITS = {
    "a": {"plant": {"young_kPa": 290.0, "damping": 0.014}, "servo": {"time_constant_s": 0.032},
          "rotation_deg": [1.5, -2.0, 1.0], "translation_mm": [1.2, -0.8, 2.0], "port": 15610},
    "b": {"plant": {"young_kPa": 250.0, "damping": 0.0075}, "servo": {"time_constant_s": 0.012},
          "rotation_deg": [-1.0, 3.0, -0.5], "translation_mm": [-2.0, 1.5, -1.0], "port": 15620},
}


def kit_toml(kit: dict) -> str:
    plant = "\n".join(f"{k} = {v!r}" for k, v in kit["plant"].items())
    servo = "\n".join(f"{k} = {v!r}" for k, v in kit["servo"].items())
    return (f'[plant]\nkind = "reduced"\nbasis = "default"\ninternal_dt_s = 0.0095\n{plant}\n'
            f"[servo]\n{servo}\n[capture]\nrotation_deg = {kit['rotation_deg']}\n"
            f"translation_mm = {kit['translation_mm']}\n")


def record(kit_path: Path, port: int, out: Path, runs) -> None:
    """Start the emulator of ``kit_path``; run ``robot`` once per (log name, extra args)."""
    emu = subprocess.Popen(CLI + ["emulate", "--plant", "reduced", "--kit", str(kit_path),
                                  "--command-port", str(port), "--data-port", str(port + 1),
                                  "--duration", "300"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([emu.stdout], [], [], 120)
        assert ready, "emulate printed nothing"
        line = emu.stdout.readline().strip()
        info = json.loads(line)
        for name, extra in runs:
            subprocess.run(CLI + ["robot", "robot/kit.toml", "--serial", info["serial"],
                                  "--natnet", line, "--log", str(out / name), "--quiet", *extra],
                           check=True, capture_output=True, text=True, timeout=120)
    finally:
        emu.terminate()
        emu.wait(timeout=20)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="synthetic-kits", help="working directory")
    parser.add_argument("--kits", default=",".join(KITS))
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.kits.split(","):
        kit = KITS[name]
        path = out / f"kit-{name}.toml"
        path.write_text(kit_toml(kit))
        tic = time.perf_counter()
        record(path, kit["port"], out, [(f"excite-{name}.csv", ["--excite"]),
                                        (f"heldout-{name}.csv", ["--excite", "--excite-scale", "1.5", "--duration", "8"]),
                                        (f"closed-loop-{name}.csv", ["--duration", "6"])])
        t_record = time.perf_counter() - tic
        tic = time.perf_counter()
        proc = subprocess.run(CLI + ["calibrate", str(out / f"excite-{name}.csv"), "--out",
                                     str(out / f"twin-{name}.toml"), "--validate",
                                     str(out / f"heldout-{name}.csv"),
                                     str(out / f"closed-loop-{name}.csv"),
                                     "--json", str(out / f"twin-{name}.json")],
                              capture_output=True, text=True)
        t_fit = time.perf_counter() - tic
        print(proc.stdout, proc.stderr, flush=True)
        if proc.returncode != 0:
            rows.append((name, "calibrate failed", "", "", ""))
            continue
        twin = json.loads((out / f"twin-{name}.json").read_text())
        sig = twin["fit"]["sigma"]
        for key, true in [*kit["plant"].items(), *kit["servo"].items()]:
            got = twin["plant"].get(key, twin["servo"].get(key))
            why = twin["fit"]["not_identified"].get(key)
            rows.append((name, key, true, got, "not identified" if why else
                         f"+- {sig.get(key, float('nan')):.2g}"))
        for i, a in enumerate("xyz"):
            rows.append((name, f"rotation {a} deg", kit["rotation_deg"][i],
                         twin["capture"]["rotation_deg"][i], f"+- {sig[f'rot_{a}_deg']:.2g}"))
        for i, a in enumerate("xyz"):
            rows.append((name, f"translation {a} mm", kit["translation_mm"][i],
                         twin["capture"]["translation_mm"][i], f"+- {sig[f't_{a}_mm']:.2g}"))
        rows.append((name, "RMS fit mm (x,y,z)", "", ", ".join(f"{v:.3f}" for v in twin["fit"]["rms_mm"]), ""))
        for label, entry in zip(("held-out x1.5 excitation", "held-out closed loop"),
                                twin["fit"]["validation"]):
            rows.append((name, f"RMS {label} mm", "",
                         ", ".join(f"{v:.3f}" for v in entry["rms_mm"]), ""))
        delay = twin["capture"].get("delay_s")
        rows.append((name, "command_delay_s (fitted)", "", f"{delay:.4f}", ""))
        rows.append((name, "wall s (record, fit)", "", f"{t_record:.0f}, {t_fit:.0f}", ""))
    print("| kit | parameter | true | recovered | sigma / note |\n|---|---|---|---|---|")
    for row in rows:
        cells = [f"{c:.4g}" if isinstance(c, float) else str(c) for c in row]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The FEM tripod's static workspace, the paper's references against it, and its contact-free range.

    python benchmarks/bench_fem_workspace.py --mesh coarse medium --out docs/figures --data /tmp/ws

For each mesh: the static map of P over SOFA's real-robot range (:mod:`softtripod.fem.workspace`,
a grid of 9^3 (coarse) or 8^3 equilibria and its cubic spline, checked against fresh solves at random
poses), the vertical range under equal angles, the largest horizontal circle at five heights
about the axis and about the rest point's vertical, the paper's references about the working
point (tracking, the three zones 10 mm out, the +-10 mm steps on y) on the full range and on the
contact-free one, the clearance of the silicone from the servo bodies, arms and base over every
grid and random pose, and the contact-free range (:mod:`softtripod.fem.contact`). Prints the
tables of docs/fem.md ("Workspace", "Contact"), writes the figures ``workspace_plan.png``,
``workspace_vertical.png`` and ``workspace_tracking.png`` to ``--out`` and the numbers
(``workspace_<mesh>.json``) and maps (``workspace_map_<mesh>.npz``, ``StaticMap.load``) to
``--data``. Measured duration (2 shared cores): 3.7 min for the coarse mesh, 17 min for the
medium one. Angles are u, rad from the kit's rest pose (printed in degrees; positive lifts P).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from softtripod.fem import contact  # noqa: E402
from softtripod.fem import workspace as ws  # noqa: E402
from softtripod.fem.tripod import Tripod  # noqa: E402
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD, servo_deg_from_u  # noqa: E402

#: Heights of the horizontal sections, mm from the rest height P0_y.
HEIGHTS_MM = (-10.0, 0.0, 10.0, 20.0, 30.0)
#: Time step of the sampled tracking reference over its period 20 pi s, s.
TRACK_DT_S = 0.1


def _deg(u):
    return np.degrees(np.asarray(u, float))


def _summary(checks):
    d = np.array([c.distance_mm for c in checks])
    margin = np.array([c.angle_margin_rad for c in checks])
    ok = d == 0.0
    return {"n": int(d.size), "reachable": int(ok.sum()), "max_distance_mm": float(d.max()),
            "min_margin_deg": float(math.degrees(margin[ok].min())) if ok.any() else None,
            "distance_mm": d.tolist()}


def run_mesh(level: str, args) -> dict:
    t_start = time.perf_counter()
    tripod = Tripod(level=level, poisson=args.poisson, formulation=args.formulation,
                    contact=args.contact)
    solver = ws.StaticSolver(tripod)
    surface = contact.SiliconeSurface(tripod)
    poses = []

    def observe(u, x):
        c = contact.clearance(tripod, x, u, surface)
        poses.append({"u": list(u), "body": c.servo_body_mm, "arm": c.servo_arm_mm,
                      "jaws": c.clamp_jaws_mm, "base": c.base_mm,
                      "ratio_min": float(contact.volume_ratios(tripod, x).min()),
                      "ratio_max": float(contact.volume_ratios(tripod, x).max())})

    grid = ws.range_grid(*(args.grid or ((2, 6) if level == "coarse" else (2, 5))))
    smap = ws.sample_static_map(tripod, grid, observe=observe, solver=solver)
    smap.save(args.data / f"workspace_map_{level}.npz")
    t_map = time.perf_counter() - t_start
    P0 = smap.P0
    print(f"\n== {level} mesh ({tripod.n_nodes} nodes): map of {grid.size}^3 poses in {t_map:.0f} s; "
          f"P0 = ({P0[0]:.2f}, {P0[1]:.2f}, {P0[2]:.2f}) mm", flush=True)

    # the spline against fresh solves at random poses (also contact samples)
    rng = np.random.default_rng(2026)
    random_u = rng.uniform(U_MIN_RAD, U_MAX_RAD, size=(args.random, 3))
    errors = []
    for u in random_u:
        x = solver.solve(u)
        errors.append(float(np.linalg.norm(smap.P(u) - tripod.top_point(x))))
        observe(u, x)
    print(f"spline vs FEM at {len(errors)} random poses: max {max(errors):.3f} mm, "
          f"median {np.median(errors):.3f} mm; worst at u = "
          f"{np.round(_deg(random_u[int(np.argmax(errors))]), 1)} deg")
    print(f"poses solved from the rest pose (the walk from the nearest one failed): "
          f"{[np.round(_deg(v), 1).tolist() for v in solver.fallbacks]}")

    # vertical range on the axis
    u_eq = np.linspace(U_MIN_RAD, U_MAX_RAD, 25)
    P_eq = ws.equal_angle_curve(solver, u_eq)
    print(f"equal angles: P_y {P_eq[0, 1]:.2f} mm at {_deg(U_MIN_RAD):.2f} deg, "
          f"{P0[1]:.2f} at 0, {P_eq[-1, 1]:.2f} at {_deg(U_MAX_RAD):.2f} deg; "
          f"off the axis at most {np.hypot(P_eq[:, 0], P_eq[:, 2]).max():.2f} mm")

    # contact-free range (before the sections, which also use it)
    if args.contact:  # with contact the whole range is used: no contact-free range
        return _targets_only(level, tripod, smap, solver, t_start, poses)
    free = contact.contact_free_range(solver)
    # the targets and circles use the recommended range (the same for every mesh)
    free_range = contact.CONTACT_FREE_RANGE_RAD
    P_free = ws.equal_angle_curve(solver, [free.lower_rad, free.upper_rad])
    print(f"contact-free range: u {free.lower_rad:+.4f} .. {free.upper_rad:+.4f} rad "
          f"({_deg(free.lower_rad):+.2f} .. {_deg(free.upper_rad):+.2f} deg, servo degrees "
          f"{servo_deg_from_u(free.lower_rad):.0f} .. {servo_deg_from_u(free.upper_rad):.0f}), "
          f"margin {free.margin_mm:g} mm; limited by {free.lower_limited_by} / "
          f"{free.upper_limited_by}; P_y {P_free[0, 1]:.2f} .. {P_free[1, 1]:.2f} mm")
    print(f"  its 27-pose check: body {free.check.servo_body_mm:.2f}, arm {free.check.servo_arm_mm:.2f}, "
          f"jaws {free.check.clamp_jaws_mm:.2f}, base {free.check.base_mm:.2f} mm; "
          f"V/V0 >= {free.min_volume_ratio:.3f}")

    # sections
    sections = []
    for dh in HEIGHTS_MM:
        h = P0[1] + dh
        entry = {"height_mm": h, "dh_mm": dh}
        for name, centre in (("axis", [0.0, h, 0.0]), ("rest", [P0[0], h, P0[2]])):
            r, az, reach = ws.largest_circle(smap, centre, args.azimuths, tol_mm=0.02)
            entry[f"radius_{name}_mm"] = r
            if name == "axis":
                entry["azimuth_rad"] = az.tolist()
                entry["reach_mm"] = reach.tolist()
                entry["binding_azimuth_deg"] = float(math.degrees(az[int(np.argmin(reach))]))
        r_free, _, _ = ws.largest_circle(smap, [0.0, h, 0.0], args.azimuths, tol_mm=0.02,
                                         range_rad=free_range)
        entry["radius_axis_free_mm"] = r_free
        sections.append(entry)
        print(f"P_y = {h:6.2f} mm ({dh:+.0f}): circle about the axis {entry['radius_axis_mm']:6.2f} mm "
              f"(binding at {entry['binding_azimuth_deg']:.0f} deg), about the rest vertical "
              f"{entry['radius_rest_mm']:6.2f} mm, axis on the contact-free range {r_free:6.2f} mm, "
              f"farthest {max(entry['reach_mm']):.2f} mm", flush=True)
    rest = sections[HEIGHTS_MM.index(0.0)]
    sectors = [ws.horizontal_reach(smap, P0, 2.0 * math.pi * k / 3.0, tol_mm=0.02) for k in range(3)]
    between = [ws.horizontal_reach(smap, P0, 2.0 * math.pi * k / 3.0 + math.pi / 3.0, tol_mm=0.02)
               for k in range(3)]
    print(f"from P0 towards motors 1, 2, 3: {', '.join(f'{r:.2f}' for r in sectors)} mm; "
          f"between them: {', '.join(f'{r:.2f}' for r in between)} mm")

    # the spline's accuracy where the rest-height circle binds
    az_b = math.radians(rest["binding_azimuth_deg"])
    edge = np.array([0.0, P0[1], 0.0]) + rest["radius_axis_mm"] * np.array(
        [math.cos(az_b), 0.0, math.sin(az_b)])
    _, u_edge, _ = ws.reach_distance(smap, edge)
    edge_error = float(ws.interpolation_error(smap, solver, [u_edge])[0])
    print(f"at the binding point of the rest-height circle (u = {np.round(_deg(u_edge), 1)} deg): "
          f"spline vs FEM {edge_error:.3f} mm")

    # the paper's references about the working point
    t = np.arange(0.0, 20.0 * math.pi, TRACK_DT_S)
    track = ws.tracking_reference(P0, t)
    printed = np.column_stack([10 * np.sin(0.5 * t) - 10, 10 * np.cos(0.6 * t) + 20,
                               10 * np.sin(0.8 * t) + 10])
    targets = {}
    for rng_name, rr in (("full", None), ("contact-free", free_range)):  # recommended range
        zones = ws.check_targets(smap, ws.zone_targets(P0), rr)
        steps = ws.check_targets(smap, ws.step_targets(P0), rr)
        tr = ws.check_targets(smap, track, rr)
        pr = ws.check_targets(smap, printed, rr)
        targets[rng_name] = {
            "zones": [{"reachable": c.reachable, "distance_mm": c.distance_mm,
                       "u_deg": _deg(c.u_rad).tolist(),
                       "margin_deg": math.degrees(c.angle_margin_rad)} for c in zones],
            "steps": [{"reachable": c.reachable, "distance_mm": c.distance_mm,
                       "u_deg": _deg(c.u_rad).tolist(),
                       "margin_deg": math.degrees(c.angle_margin_rad)} for c in steps],
            "tracking": _summary(tr), "printed_tracking": _summary(pr)}
        print(f"[{rng_name} range] zones 10 mm out: " + "; ".join(
            f"{k + 1}: " + (f"reachable, u {np.round(_deg(c.u_rad), 1)} deg, margin "
                           f"{math.degrees(c.angle_margin_rad):.1f} deg" if c.reachable
                           else f"out by {c.distance_mm:.2f} mm") for k, c in enumerate(zones)))
        print(f"[{rng_name} range] steps: " + "; ".join(
            f"{name}: " + (f"reachable, margin {math.degrees(c.angle_margin_rad):.1f} deg"
                           if c.reachable else f"out by {c.distance_mm:.2f} mm")
            for name, c in zip(("+10 mm", "-10 mm"), steps)))
        for name, s in (("tracking about P0", targets[rng_name]["tracking"]),
                        ("printed tracking (absolute)", targets[rng_name]["printed_tracking"])):
            print(f"[{rng_name} range] {name}: {s['reachable']}/{s['n']} samples reachable, "
                  f"farthest out {s['max_distance_mm']:.2f} mm", flush=True)

    # contact over every pose solved
    worst = {k: min(poses, key=lambda p: p[k]) for k in ("body", "arm", "jaws", "base", "ratio_min")}
    for k, p in worst.items():
        print(f"over {len(poses)} poses (grid + random): smallest {k} {p[k]:.3f} at u = "
              f"{np.round(_deg(p['u']), 1)} deg")
    duration = time.perf_counter() - t_start
    print(f"{level}: {duration:.0f} s", flush=True)
    return {"level": level, "n_nodes": tripod.n_nodes, "grid_rad": grid.tolist(),
            "P0_mm": P0.tolist(), "spline_error_mm": {"max": max(errors),
                                                      "median": float(np.median(errors)),
                                                      "at_rest_circle_edge": edge_error},
            "equal_u_rad": u_eq.tolist(), "equal_P_mm": P_eq.tolist(),
            "sections": sections, "towards_motors_mm": sectors, "between_motors_mm": between,
            "targets": targets, "tracking_t_s": t.tolist(),
            "contact_free": {"lower_rad": free.lower_rad, "upper_rad": free.upper_rad,
                             "lower_servo_deg": float(servo_deg_from_u(free.lower_rad)),
                             "upper_servo_deg": float(servo_deg_from_u(free.upper_rad)),
                             "margin_mm": free.margin_mm, "lower_by": free.lower_limited_by,
                             "upper_by": free.upper_limited_by, "P_y_mm": P_free[:, 1].tolist(),
                             "check": {"body": free.check.servo_body_mm,
                                       "arm": free.check.servo_arm_mm,
                                       "jaws": free.check.clamp_jaws_mm,
                                       "base": free.check.base_mm},
                             "min_volume_ratio": free.min_volume_ratio},
            "contact_worst": worst, "n_contact_poses": len(poses),
            "fallbacks_deg": [_deg(v).tolist() for v in solver.fallbacks],
            "map_s": t_map, "duration_s": duration}


def _targets_only(level, tripod, smap, solver, t_start, poses) -> dict:
    """The reach and the paper's targets over the whole range (the physics of --contact)."""
    P0 = smap.P0
    zones = ws.check_targets(smap, ws.zone_targets(P0), None)
    steps = ws.check_targets(smap, ws.step_targets(P0), None)
    sectors = [ws.horizontal_reach(smap, P0, 2.0 * math.pi * k / 3.0, tol_mm=0.02) for k in range(3)]
    r_rest, _, _ = ws.largest_circle(smap, [0.0, P0[1], 0.0], 72, tol_mm=0.02)
    print(f"[whole range, contact] largest circle at the rest height {r_rest:.2f} mm; from P0 "
          f"towards motors 1, 2, 3: {', '.join(f'{r:.2f}' for r in sectors)} mm")
    print("[whole range, contact] zones 10 mm out: " + "; ".join(
        f"{k + 1}: " + (f"reachable, u {np.round(_deg(c.u_rad), 1)} deg, margin "
                       f"{math.degrees(c.angle_margin_rad):.1f} deg" if c.reachable
                       else f"out by {c.distance_mm:.2f} mm") for k, c in enumerate(zones)))
    print("[whole range, contact] steps: " + "; ".join(
        f"{name}: " + (f"reachable, margin {math.degrees(c.angle_margin_rad):.1f} deg"
                       if c.reachable else f"out by {c.distance_mm:.2f} mm")
        for name, c in zip(("+10 mm", "-10 mm"), steps)))
    worst = {k: min(poses, key=lambda p: p[k]) for k in ("body", "arm", "jaws", "base")}
    for k, p in worst.items():
        print(f"over {len(poses)} poses: smallest {k} {p[k]:.3f} at u = "
              f"{np.round(_deg(p['u']), 1)} deg")
    duration = time.perf_counter() - t_start
    print(f"{level}: {duration:.0f} s", flush=True)
    return {"level": level, "P0_mm": P0.tolist(), "rest_circle_mm": r_rest,
            "towards_motors_mm": sectors, "contact_worst": worst,
            "zones": [{"reachable": c.reachable, "distance_mm": c.distance_mm} for c in zones],
            "steps": [{"reachable": c.reachable, "distance_mm": c.distance_mm} for c in steps],
            "duration_s": duration}


def plot(results: list[dict], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from softtripod.model.frame import zone_direction

    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(HEIGHTS_MM)))
    fig, axes = plt.subplots(1, len(results), figsize=(5.2 * len(results), 5.0), squeeze=False)
    for ax, res in zip(axes[0], results):
        P0 = np.array(res["P0_mm"])
        for colour, sec in zip(colours, res["sections"]):
            az = np.array(sec["azimuth_rad"] + sec["azimuth_rad"][:1])
            r = np.array(sec["reach_mm"] + sec["reach_mm"][:1])
            ax.plot(r * np.cos(az), r * np.sin(az), color=colour,
                    label=f"P_y {sec['height_mm']:.1f} mm (circle {sec['radius_axis_mm']:.1f})")
        for k in (1, 2, 3):
            d = zone_direction(k)
            ax.plot([0, 40 * d[0]], [0, 40 * d[2]], color="0.7", lw=0.8, ls=":")
            ax.annotate(f"motor {k}", (42 * d[0], 42 * d[2]), ha="center", fontsize=8)
        z = ws.zone_targets(P0)
        ax.plot(z[:, 0], z[:, 2], "r+", ms=10, label="zone targets (10 mm)")
        ax.set_aspect("equal")
        ax.set_xlim(-48, 48)
        ax.set_ylim(-48, 48)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_title(f"{res['level']} mesh: reachable P in plan, about the axis")
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "workspace_plan.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for res, style in zip(results, ("-", "--", ":")):
        u = _deg(res["equal_u_rad"])
        P = np.array(res["equal_P_mm"])
        ax.plot(u, P[:, 1], style, color="C0", label=f"{res['level']}: P_y")
        lo, hi = _deg(contact.CONTACT_FREE_RANGE_RAD)
        ax.axvspan(lo, hi, color="C2", alpha=0.08)
        ax.axvline(lo, color="C2", ls=style, lw=0.8)
        ax.axvline(hi, color="C2", ls=style, lw=0.8, label="recommended contact-free range")
        P0y = res["P0_mm"][1]
        ax.axhline(P0y + 10, color="C3", ls=style, lw=0.8)
        ax.axhline(P0y - 10, color="C3", ls=style, lw=0.8, label=f"{res['level']}: P0_y +- 10 mm")
    ax.set_xlabel("u on all three arms (deg from the rest pose)")
    ax.set_ylabel("P_y (mm)")
    ax.set_title("Height of P under equal angles, SOFA's real-robot range")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "workspace_vertical.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    for res, style in zip(results, ("-", "--", ":")):
        t = np.array(res["tracking_t_s"])
        for name, colour in (("full", "C0"), ("contact-free", "C1")):
            d = res["targets"][name]["tracking"]["distance_mm"]
            ax.plot(t, d, style, color=colour, lw=1.0, label=f"{res['level']}, {name} range")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to the reachable set (mm)")
    ax.set_title("Tracking reference P0 + 10 (sin .5t, cos .6t, sin .8t) mm: static reachability")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "workspace_tracking.png", dpi=110)
    plt.close(fig)


def table(results: list[dict]) -> None:
    print("\n| mesh | P0 (mm) | P_y range (mm) | " + " | ".join(
        f"circle at {sec['dh_mm']:+.0f} mm" for sec in results[0]["sections"]) + " |")
    print("|---|---|---|" + "---|" * len(results[0]["sections"]))
    for res in results:
        P = np.array(res["equal_P_mm"])
        P0 = res["P0_mm"]
        cells = [f"{s['radius_axis_mm']:.1f} / {s['radius_rest_mm']:.1f} / "
                 f"{s['radius_axis_free_mm']:.1f}" for s in res["sections"]]
        print(f"| {res['level']} | ({P0[0]:.2f}, {P0[1]:.2f}, {P0[2]:.2f}) | "
              f"{P[0, 1]:.1f} .. {P[-1, 1]:.1f} | " + " | ".join(cells) + " |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mesh", nargs="+", default=["coarse"],
                        choices=("coarse", "medium", "fine"), help="mesh levels (coarse)")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"),
                        help="folder of the figures and the JSON numbers (docs/figures)")
    parser.add_argument("--grid", nargs=2, type=int, default=None, metavar=("BELOW", "ABOVE"),
                        help="grid intervals per arm below and above u = 0 (default 2 6 on the "
                             "coarse mesh: 9 angles, 14-15 deg apart; 2 5 on the others: 8 angles)")
    parser.add_argument("--azimuths", type=int, default=72,
                        help="azimuths per horizontal section (72: every 5 deg)")
    parser.add_argument("--random", type=int, default=16,
                        help="random poses for the spline check and the contact sample (16)")
    parser.add_argument("--data", type=Path, default=None,
                        help="folder of the JSON numbers and the maps (default: --out)")
    parser.add_argument("--poisson", type=float, default=0.45, help="Poisson's ratio (0.45)")
    parser.add_argument("--formulation", default="standard",
                        choices=("standard", "nodal-pressure"), help="element formulation")
    parser.add_argument("--contact", action="store_true",
                        help="penalty contact with the servo parts: reach and targets over the "
                             "whole range (no figures)")
    parser.add_argument("--plot-only", action="store_true",
                        help="redraw the figures and the table from the JSON files in --data")
    args = parser.parse_args(argv)
    args.data = args.out if args.data is None else args.data
    args.out.mkdir(parents=True, exist_ok=True)
    args.data.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = []
    for level in args.mesh:
        path = args.data / f"workspace_{level}.json"
        if args.plot_only:
            results.append(json.loads(path.read_text()))
            continue
        res = run_mesh(level, args)
        if args.contact:
            path = args.data / f"workspace_{level}_contact.json"
        path.write_text(json.dumps(res, indent=1))
        results.append(res)
    if args.contact:
        print(f"\ntotal {time.perf_counter() - t0:.0f} s")
        return 0
    plot(results, args.out)
    table(results)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

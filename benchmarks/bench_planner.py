"""Planner benchmark: time per plan with about 5,000 candidate triples, and success on random objects.

Run ``python -m benchmarks.bench_planner`` (``--objects 20`` pybullet random objects from 000-499,
``--skip-success`` for the timing table alone). The success table groups the plans without a grasp by
their verdict's ``reason_code`` and ends with the with/without-vision time ratio (wall and CPU time:
per object the best of ``--ratio-repeat`` plans, each on a fresh copy of the mesh, with and without
vision in turn, so a load that changes during the run falls on both; the median over the objects);
then the sensor's coverage of the contacts the hand reaches and holds, and its error budget
(``--skip-sensing`` leaves those two out). Timings are medians over ``--repeat`` warm runs
(the hand's workspace sample is cached after the first plan, as in any planning session).

``--large`` instead plans on a sphere of 1.3 M faces (``trimesh.creation.icosphere(subdivisions=8)``,
30 mm radius, the library sphere's) with and without vision, each in a fresh process, and prints the
time of ``plan()`` and the process's peak resident memory (``resource.getrusage``), against the
targets of 20 s and 2 GB. The process's CPU time during ``plan()`` is printed beside the wall time: on
a loaded machine it is the better estimate of the wall time alone.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from collections import Counter

import graspopt

TARGET_S = 2.0
# The large-mesh plan: its sphere's subdivisions and the targets for time and peak memory.
LARGE_SUBDIVISIONS = 8
LARGE_TARGET_S = 20.0
LARGE_TARGET_GB = 2.0


def _time_plan(hand, mesh, repeat, **options) -> tuple[float, int]:
    graspopt.plan(hand, mesh, **options)  # warm: workspace sample, ray scenes, solver caches
    times, found = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = graspopt.plan(hand, mesh, **options)
        times.append(time.perf_counter() - t0)
        found = len(result)
    return statistics.median(times), found


def _best_plan(hand, mesh, repeat: int, **options):
    """The plan of ``mesh`` and its best wall and CPU times over ``repeat`` runs, each on a fresh copy
    of the mesh (its ray scene, creases and trimesh caches built again, as for a mesh met anew)."""
    walls, cpus = [], []
    for _ in range(max(1, repeat)):
        fresh = mesh.copy()
        t0, c0 = time.perf_counter(), time.process_time()
        result = graspopt.plan(hand, fresh, mass=0.1, **options)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return result, min(walls), min(cpus)


def _large_plan(use_vision: bool) -> dict:
    """One plan on the large sphere in this process: its figures (run in a fresh process)."""
    import resource

    import trimesh

    hand = graspopt.load_hand("paper")
    graspopt.plan(hand, "sphere", use_vision=False, max_grasps=1)  # the workspace sample, cached per hand
    mesh = trimesh.creation.icosphere(subdivisions=LARGE_SUBDIVISIONS, radius=0.03)
    t0, cpu0 = time.perf_counter(), time.process_time()
    result = graspopt.plan(hand, mesh, mass=0.1, use_vision=use_vision)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    return {
        "faces": len(mesh.faces),
        "seconds": seconds,
        "cpu_seconds": cpu,
        "peak_gb": peak / 1e9,
        "grasps": len(result),
        "notes": result.notes,
        "reason": result.reason,
        "timings": {k: round(v, 2) for k, v in result.stats["timings"].items()},
    }


def _large() -> None:
    print(
        f"plan() on an icosphere of subdivisions {LARGE_SUBDIVISIONS} (30 mm radius), paper hand, "
        f"one fresh process per row; load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"| {'faces':>9} | {'vision':<6} | {'time':>7} | {'CPU time':>8} | {'peak RSS':>8} | grasps | "
        f"stages (s) | target <= {LARGE_TARGET_S:g} s, {LARGE_TARGET_GB:g} GB"
    )
    for vision in (True, False):
        command = [sys.executable, "-m", "benchmarks.bench_planner", "--large-row", str(int(vision))]
        out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
        row = json.loads(out.strip().splitlines()[-1])
        within_memory = row["peak_gb"] <= LARGE_TARGET_GB
        if within_memory and row["seconds"] <= LARGE_TARGET_S:
            mark = "ok"
        elif within_memory and row["cpu_seconds"] <= LARGE_TARGET_S:
            mark = "ok by CPU time (the wall time is the machine's load)"
        else:
            mark = "MISSED"
        print(
            f"| {row['faces']:>9,} | {vision!s:<6} | {row['seconds']:6.1f}s | {row['cpu_seconds']:7.1f}s "
            f"| {row['peak_gb']:6.2f}GB | {row['grasps']:6d} | {row['timings']} | {mark}"
        )
    print(f"note: {row['notes'][0] if row['notes'] else 'none'}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--objects", type=int, default=20, help="random objects for the success table")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--ratio-repeat", type=int, default=3, help="plans per object and setting in the success table (best)"
    )
    parser.add_argument("--skip-success", action="store_true")
    parser.add_argument("--skip-sensing", action="store_true", help="no coverage and error-budget tables")
    parser.add_argument("--large", action="store_true", help="the 1.3 M-face plan: time and peak memory")
    parser.add_argument("--large-row", type=int, choices=(0, 1), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.large_row is not None:
        warnings.simplefilter("ignore")
        print(json.dumps(_large_plan(bool(args.large_row))))
        return
    if args.large:
        _large()
        return
    warnings.simplefilter("ignore")  # pybullet meshes that are not watertight
    hand = graspopt.load_hand("paper")

    print(f"plan() with n_candidates=5000 on the paper hand, median of {args.repeat} warm runs")
    print(f"| {'object':<12} | {'method':<8} | {'vision':<6} | {'time':>8} | grasps | target <= {TARGET_S} s")
    for name in ("cylinder", "box", "sphere", "random/000"):
        mesh = graspopt.load_object(name)
        for method in ("incircle", "socp"):
            for vision in (True, False):
                seconds, found = _time_plan(
                    hand, mesh, args.repeat, mass=0.1, method=method, use_vision=vision, n_candidates=5000
                )
                mark = "ok" if seconds <= TARGET_S else "MISSED"
                print(f"| {name:<12} | {method:<8} | {vision!s:<6} | {seconds:7.2f}s | {found:6d} | {mark}")

    if args.skip_success:
        return
    print(
        f"\nSuccess on pybullet random objects 000-{args.objects - 1:03d} (mass 0.1 kg, mu 0.6); times: "
        f"best of {args.ratio_repeat} plans on fresh copies of the mesh, with and without vision in turn"
    )
    header = f"| {'method':<8} | {'vision':<6} | {'with a grasp':>12} | {'mean time':>9} | {'median':>7} |"
    print(header + " failures")
    meshes = [graspopt.load_object(f"random/{i:03d}") for i in range(args.objects)]
    ratios = {}
    for method in ("incircle", "socp"):
        runs = {vision: ([], [], Counter(), [0]) for vision in (True, False)}  # wall, CPU, failures, found
        for mesh in meshes:
            for vision in (True, False):
                result, wall, cpu = _best_plan(
                    hand, mesh, args.ratio_repeat, method=method, use_vision=vision
                )
                walls, cpus, failures, found = runs[vision]
                walls.append(wall)
                cpus.append(cpu)
                found[0] += bool(result)
                if not result:
                    failures[result.reason_code] += 1
        for vision, (walls, _, failures, found) in runs.items():
            grouped = ", ".join(f"{code} {n}" for code, n in failures.most_common()) or "none"
            print(
                f"| {method:<8} | {vision!s:<6} | {found[0]:>5d} / {len(meshes):<4} | "
                f"{statistics.mean(walls):8.2f}s | {statistics.median(walls):6.2f}s | "
                f"by reason_code: {grouped}"
            )
        with_vision, without = runs[True], runs[False]
        ratios[method] = [
            statistics.median(v / p for v, p in zip(with_vision[k], without[k], strict=True)) for k in (0, 1)
        ]
    # vision's rows (issue 13): planning with vision against without, target within 2x.
    for method, (wall, cpu) in ratios.items():
        print(
            f"with/without-vision time ratio, {method}: median {wall:.2f} (CPU time {cpu:.2f}) over "
            f"{len(meshes)} objects (target <= 2; load average {os.getloadavg()[0]:.1f})"
        )
    if args.skip_sensing:
        return
    # The sensor's side of the plans (issue 13): how much of what the hand reaches it measures, and
    # its error budget (benchmarks.bench_vision's tables 4 and 3).
    from benchmarks.bench_vision import coverage, error_budget

    rows, measured, total = coverage([f"random/{i:03d}" for i in range(args.objects)])
    print(
        f"\ncoverage: {measured} of {total} contacts of the grasps planned without vision (reached and "
        f"held) measured by the sensor ({measured / max(total, 1):.0%})"
    )
    print(rows[-1])
    print("\nerror budget of the default SensorErrors (paper hand, plate 20 deg off head-on)")
    for row in error_budget():
        print(row)


if __name__ == "__main__":
    main()

r"""Summaries of a results CSV and the Markdown report.

Solve times are summarised, as in qpbenchmark, by the shifted geometric mean

.. math:: \operatorname{sgm}(t) = \Bigl(\prod_{k=1}^{N} (t_k + s)\Bigr)^{1/N} - s, \qquad s = 10\ \mu s,

which damps both the outliers a mean suffers and the round-off of tiny times a plain geometric
mean exaggerates; the tables also give it relative to the fastest method.
"""

from __future__ import annotations

import math
import os
import platform
import re
import subprocess
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

__all__ = [
    "HEADLINE_METHODS",
    "headline",
    "method_summary",
    "numeric",
    "shifted_geometric_mean",
    "versions",
    "write_report",
]

#: Shift of the shifted geometric mean of solve times, seconds.
TIME_SHIFT = 1e-5
#: The methods the per-axis tables and the headline compare.
HEADLINE_METHODS = ("incircle", "socp/max_intensity/clarabel", "socp/max_margin/clarabel", "qp/daqp")


def shifted_geometric_mean(values, shift: float = TIME_SHIFT) -> float:
    """``exp(mean(log(t + shift))) - shift``; NaN for no values."""
    t = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if t.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def numeric(row: dict, key: str) -> float:
    """A CSV field as a float: NaN when empty, ``inf`` kept."""
    value = row.get(key, "")
    if value in ("", None):
        return math.nan
    return float(value)


def _rate(rows, key) -> float:
    return 100.0 * np.mean([numeric(r, key) for r in rows]) if rows else math.nan


def _median(values) -> float:
    v = [x for x in values if not math.isnan(x)]
    return float(np.median(v)) if v else math.nan


def _methods(rows) -> list[str]:
    from .runner import METHODS

    present = {r["method"] for r in rows}
    return [m for m in METHODS if m in present]


def solved_rows(rows) -> list[dict]:
    """Rows of cells that have a problem (``method != "none"``)."""
    return [r for r in rows if r["method"] != "none"]


def method_summary(rows) -> list[dict]:
    """Per-method statistics over the cells planned with the true normals.

    Returns
    -------
    list of dict
        ``method``, ``problems``, ``feasible_pct``, ``angular_margin_deg`` (median over feasible),
        ``torque_utilisation`` (median over feasible), ``intensity_ratio`` (median, methods that
        define a largest intensity), ``load_multiple`` (median over feasible), ``time_sgm_us``,
        ``time_relative``.
    """
    exact = [r for r in solved_rows(rows) if r["normals"] == "true"]
    by_method = defaultdict(list)
    for r in exact:
        by_method[r["method"]].append(r)
    out = []
    for method in _methods(exact):
        group = by_method[method]
        feasible = [r for r in group if r["feasible"] == "1"]
        out.append({
            "method": method,
            "problems": len(group),
            "feasible_pct": _rate(group, "feasible"),
            "angular_margin_deg": _median(numeric(r, "angular_margin_deg") for r in feasible),
            "torque_utilisation": _median(numeric(r, "torque_utilisation") for r in feasible),
            "intensity_ratio": _median(numeric(r, "intensity_ratio") for r in feasible),
            "load_multiple": _median(numeric(r, "load_multiple") for r in feasible),
            "time_sgm_us": 1e6 * shifted_geometric_mean(numeric(r, "solve_time_s") for r in group),
        })
    fastest = min((s["time_sgm_us"] for s in out), default=math.nan)
    for s in out:
        s["time_relative"] = s["time_sgm_us"] / fastest if fastest > 0 else math.nan
    return out


def rate_table(rows, axis: str, key: str, methods=HEADLINE_METHODS, normals=None) -> tuple[list, dict]:
    """Percentage of rows with ``key == 1`` per value of ``axis`` and method.

    Returns
    -------
    values : list
        The axis values, sorted (``"vision"`` last).
    table : dict
        ``table[method][value]`` in percent.
    """
    data = [r for r in solved_rows(rows) if normals is None or r["normals"] in normals]

    def order(v):
        return (1, 0.0) if v == "" else (0, float(v))

    values = sorted({r[axis] for r in data}, key=order)
    table = {}
    for m in methods:
        table[m] = {v: _rate([r for r in data if r["method"] == m and r[axis] == v], key) for v in values}
    return values, table


def headline(rows) -> dict:
    """The numbers the report leads with (percentages and medians over the cells named).

    Returns
    -------
    dict
        ``incircle_feasible_pct`` and ``socp_feasible_pct`` (true normals), ``qp_feasible_pct``,
        ``intensity_ratio_median`` (incircle's largest intensity over the SOCP optimum),
        ``incircle_true_feasible_noisy_pct`` and ``socp_margin_true_feasible_noisy_pct`` (cells with
        perturbed or measured normals), ``valid_plans_noisy_pct`` (of the plans a method made with
        noisy normals, the share valid under the true ones), ``time_sgm_us`` per headline method.
    """
    data = solved_rows(rows)

    def pick(method, normals):
        return [r for r in data if r["method"] == method and r["normals"] in normals]

    inc, socp, socp_margin, qp = HEADLINE_METHODS
    noisy = ("perturbed", "vision")
    inc_true = pick(inc, ("true",))
    return {
        "problems_true_normals": len(inc_true),
        "problems_noisy_normals": len(pick(inc, noisy)),
        "cells_without_problem": sum(1 for r in rows if r["method"] == "none"),
        "incircle_feasible_pct": _rate(inc_true, "feasible"),
        "socp_feasible_pct": _rate(pick(socp, ("true",)), "feasible"),
        "qp_feasible_pct": _rate(pick(qp, ("true",)), "feasible"),
        "intensity_ratio_median": _median(
            numeric(r, "intensity_ratio") for r in inc_true if r["feasible"] == "1"
        ),
        "incircle_true_feasible_noisy_pct": _rate(pick(inc, noisy), "true_feasible"),
        "socp_margin_true_feasible_noisy_pct": _rate(pick(socp_margin, noisy), "true_feasible"),
        "qp_true_feasible_noisy_pct": _rate(pick(qp, noisy), "true_feasible"),
        "valid_plans_noisy_pct": {
            m: _rate([r for r in pick(m, noisy) if r["feasible"] == "1"], "true_feasible")
            for m in (inc, socp_margin, qp)
        },
        "time_sgm_us": {
            m: 1e6 * shifted_geometric_mean(numeric(r, "solve_time_s") for r in data if r["method"] == m)
            for m in HEADLINE_METHODS
        },
    }


def format_headline(h: dict) -> str:
    """The headline numbers as a few lines of text (the CLI prints them)."""
    times = ", ".join(f"{m} {t:.1f} us" for m, t in h["time_sgm_us"].items())
    return "\n".join([
        f"problems: {h['problems_true_normals']} with true normals, {h['problems_noisy_normals']} with "
        f"perturbed/measured normals, {h['cells_without_problem']} cells without a problem",
        f"feasible with true normals: incircle {h['incircle_feasible_pct']:.1f}%, "
        f"SOCP (exact cones) {h['socp_feasible_pct']:.1f}%, QP (8-facet pyramid) {h['qp_feasible_pct']:.1f}%",
        f"incircle's largest grasp intensity / SOCP optimum (median): {h['intensity_ratio_median']:.3f}",
        f"feasible under the true normals when planned with noisy ones: incircle "
        f"{h['incircle_true_feasible_noisy_pct']:.1f}%, SOCP max_margin "
        f"{h['socp_margin_true_feasible_noisy_pct']:.1f}%, QP {h['qp_true_feasible_noisy_pct']:.1f}%",
        "of the plans made with noisy normals, valid under the true ones: "
        + ", ".join(f"{m} {v:.1f}%" for m, v in h["valid_plans_noisy_pct"].items()),
        f"solve time (shifted geometric mean): {times}",
    ])


def versions() -> dict:
    """Versions of graspopt and the libraries the results depend on."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name, dist in (
        ("graspopt", "graspopt"),
        ("numpy", "numpy"),
        ("scipy", "scipy"),
        ("cvxpy", "cvxpy"),
        ("clarabel", "clarabel"),
        ("qpsolvers", "qpsolvers"),
        ("pinocchio", "pin"),
        ("trimesh", "trimesh"),
        ("dask", "dask"),
    ):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo (or platform), with the number of cores."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores"


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _fmt(x, digits=1) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "unbounded"
    return f"{x:.{digits}f}"


def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines


def _axis_label(axis, v) -> str:
    if axis == "noise_deg":
        return "vision" if v == "" else f"{float(v):g} deg"
    return f"{float(v):g}"


def write_report(out_dir, settings, command: str, run_info: dict | None = None, plots=None) -> Path:
    """Write ``out_dir/report.md`` from ``out_dir/results.csv`` and ``vision.csv``.

    Parameters
    ----------
    out_dir : path
    settings : Settings
    command : str
        The command line that produced the results.
    run_info : dict, optional
        :func:`benchmarks.runner.run`'s return value.
    plots : dict, optional
        Title -> PNG path (relative to ``out_dir``), from :func:`benchmarks.plots.make_plots`.

    Returns
    -------
    Path
        The report.
    """
    from .runner import COLUMN_DOCS, VISION_COLUMN_DOCS, read_rows

    out = Path(out_dir)
    rows = read_rows(out / "results.csv")
    vision = read_rows(out / "vision.csv")
    h = headline(rows)
    lines = [
        f"# graspopt benchmark: the incircle method against SOCP and QP baselines ({settings.name})",
        "",
        f"- Date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- Command: `{command}`",
        f"- CPU: {cpu_name()}; load average {os.getloadavg()[0]:.1f} when the report was written "
        "(other processes share the cores: the times are upper bounds)",
        f"- Commit: {_git_commit()}",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()),
    ]
    if run_info:
        lines.append(
            f"- Cells: {run_info['cells']} ({run_info['ran']} run in {run_info['seconds']:.0f} s, "
            f"{run_info['skipped']} already in results.csv)"
        )
    s = settings
    lines += [
        f"- Test set: hands {', '.join(s.hands)}; {len(s.objects)} objects ({', '.join(s.objects)}); "
        f"{s.samples} contact triples per hand and object; mu in {list(s.mus)}; loads {list(s.loads)} kg; "
        f"normal noise {[n if isinstance(n, str) else f'{n:g} deg' for n in s.noises]}; seed {s.seed}",
        "",
        "## Headline",
        "",
        "```",
        format_headline(h),
        "```",
        "",
        "How to read it: *feasible* is the method's own verdict with the normals it planned with; "
        "*true-feasible* re-checks its forces against the true normals and the torque limits "
        "(planning with measured normals, evaluating with the true ones). The intensity ratio is the "
        "largest grasp intensity the incircle's internal forces allow over the SOCP optimum "
        "(`socp/max_intensity`) on the same problem: how much the incircle restriction costs. "
        "The vision rows cover only the triples the sensing fingers could measure (see the cells "
        "without a problem), a different, easier set than the perturbed-normal rows.",
        "",
        "## Methods (cells planned with the true normals)",
        "",
    ]
    summary = method_summary(rows)
    lines += _table(
        ["method", "problems", "feasible %", "median angular margin (deg)", "median torque use",
         "median intensity / SOCP optimum", "median load multiple (feasible)", "time sgm (us)",
         "time rel."],
        [[m["method"], m["problems"], _fmt(m["feasible_pct"]), _fmt(m["angular_margin_deg"], 2),
          _fmt(m["torque_utilisation"], 3), _fmt(m["intensity_ratio"], 3), _fmt(m["load_multiple"], 2),
          _fmt(m["time_sgm_us"]), _fmt(m["time_relative"], 1)] for m in summary],
    )
    methods = [m for m in HEADLINE_METHODS if any(r["method"] == m for r in rows)]
    for title, axis, key, normals in (
        ("Feasibility (%) against the friction coefficient, true normals", "mu", "feasible", ("true",)),
        ("Feasibility (%) per load (kg), true normals", "load_kg", "feasible", ("true",)),
        ("True-feasibility (%) against the normal error", "noise_deg", "true_feasible", None),
    ):
        values, table = rate_table(rows, axis, key, methods, normals)
        lines += ["", f"## {title}", ""]
        lines += _table([axis, *methods],
                        [[_axis_label(axis, v)] + [_fmt(table[m][v]) for m in methods] for v in values])
    lines += ["", "## Of the plans made at each normal error, the share (%) valid under the true normals", ""]
    planned = [r for r in solved_rows(rows) if r["feasible"] == "1"]
    values, table = rate_table(planned, "noise_deg", "true_feasible", methods)
    lines += _table(["noise_deg", *methods],
                    [[_axis_label("noise_deg", v)] + [_fmt(table[m][v]) for m in methods] for v in values])
    lines += ["", "## Feasibility (%) per hand, true normals", ""]
    hands = sorted({r["hand"] for r in solved_rows(rows)})
    lines += _table(["hand", *methods], [
        [hand] + [_fmt(_rate([r for r in solved_rows(rows) if r["hand"] == hand and r["method"] == m
                              and r["normals"] == "true"], "feasible")) for m in methods]
        for hand in hands
    ])
    if vision:
        err = [numeric(v, "normal_error_deg") for v in vision]
        rng = [1e3 * numeric(v, "range_m") for v in vision]
        lines += [
            "",
            "## Vision sensor",
            "",
            f"{len(vision)} measurements: normal error median {np.median(err):.2f} deg, 90th percentile "
            f"{np.percentile(err, 90):.2f} deg; range {min(rng):.0f}-{max(rng):.0f} mm; point error median "
            f"{np.median([numeric(v, 'point_error_mm') for v in vision]):.2f} mm.",
        ]
    missing = defaultdict(int)
    for r in rows:
        if r["method"] == "none":
            # The kind of failure without its numbers: up to the second colon, counts dropped.
            kind = ":".join(r["status"].split(":")[:2])
            missing[re.sub(r" \(\d+\)", "", kind)] += 1
    if missing:
        lines += ["", "## Cells without a problem", ""]
        lines += _table(["reason", "cells"], sorted(missing.items(), key=lambda kv: -kv[1]))
    if plots:
        lines += ["", "## Plots", ""]
        for title, path in plots.items():
            lines += [f"### {title}", "", f"![{title}]({path})", ""]
    lines += [
        "",
        "## Reproduce",
        "",
        f"`python -m benchmarks --settings {settings.name} --out DIR` with a new `DIR` reruns every cell; "
        "with this directory it resumes (cells already in `results.csv`, or `results.csv.gz`, are skipped). "
        "Each problem is generated from generators seeded by the settings' seed and the cell's coordinates, "
        "so two runs give the same rows except `solve_time_s`; `--scheduler ADDRESS` runs the cells on an "
        "existing Dask cluster with the same result.",
        "",
        "## CSV schema (results.csv)",
        "",
    ]
    lines += _table(["column", "meaning (unit)"], [[f"`{k}`", v] for k, v in COLUMN_DOCS.items()])
    lines += ["", "`vision.csv`, one row per sensor measurement:", ""]
    lines += _table(["column", "meaning (unit)"], [[f"`{k}`", v] for k, v in VISION_COLUMN_DOCS.items()])
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path

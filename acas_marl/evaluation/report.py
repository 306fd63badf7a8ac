"""The text report that ``acas-marl evaluate`` prints."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

#: The one name of the baseline, everywhere a report names it.
BASELINE = ("straight flight: every learning aircraft flies straight along its initial heading "
            "(the paper's fly-to-goal agent, which starts on course)")


def _fmt_ci(lo: float | None, hi: float | None, pct: bool = True) -> str:
    def f(x: float | None) -> str:
        if x is None:
            return "inf"
        return f"{100 * x:.3g} %" if pct else f"{x:.3g}"

    return f"[{f(lo)}, {f(hi)}]"


def pct(count: int, n: int) -> str:
    """``count / n`` in percent with two decimals, or as many more as it takes for a count
    that is neither 0 nor ``n`` to read neither ``0.00 %`` nor ``100.00 %``."""
    if n <= 0:
        return "-"
    p = 100.0 * count / n
    d = 2
    while 0 < count < n and round(p, d) in (0.0, 100.0) and d < 12:
        d += 1
    return f"{p:.{d}f} %"


def format_report(summary: Mapping[str, Any]) -> str:
    """The outcome table and the headline numbers, as printed by ``acas-marl evaluate``."""
    runs = [(k, summary[k]) for k in ("policy", "baseline") if k in summary]
    n = summary["episodes"]
    primary = summary.get("primary_aircraft", "ownship")
    n_aircraft = int(summary.get("n_aircraft", 2))
    r_nmac = summary.get("r_nmac")
    nmac_def = "NMAC: two aircraft closer than the sum of their collision radii"
    if r_nmac is not None:
        nmac_def += f" ({r_nmac:.4g} m)"
    lines = [
        f"scenario {summary['scenario']!r}, {n} encounters (seed {summary['seed']}), "
        f"policy {summary['policy_name']}; both runs fly the same encounters",
        f"baseline: {summary.get('baseline_name', BASELINE)}",
        f"{nmac_def} at any time in a step; loss of separation: closer than D_safe "
        f"({summary['d_safe']:.4g} m)",
    ]
    if settings := summary.get("applied_settings"):
        lines.append(f"policy settings applied to the scenario: {settings}")
    if n_aircraft > 2:
        lines.append(f"outcomes, separation and path are those of {primary}; P(NMAC) is given "
                     f"for {primary} and for any pair of the {n_aircraft} aircraft")
    lines += ["", f"{primary + ' outcome':<16}" + "".join(f"{name:>22}" for name, _ in runs)]
    for key in ("goal", "collision", "timeout"):
        cells = "".join(
            f"{s['outcomes'][key]:>10d} ({pct(s['outcomes'][key], n):>9})" for _, s in runs
        )
        lines.append(f"{key.upper():<16}{cells}")
    lines.append("")

    def row(label: str, fn: Callable[[Mapping[str, Any]], str]) -> None:
        lines.append(f"{label:<34}" + "".join(f"{fn(s):>26}" for _, s in runs))

    if n_aircraft > 2 and all("p_nmac_primary" in s for _, s in runs):
        row(f"P(NMAC of {primary})", lambda s: f"{100 * s['p_nmac_primary']:.4g} %")
        row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["p_nmac_primary_ci95"]))
        row("P(NMAC, any pair)", lambda s: f"{100 * s['p_nmac']:.4g} %")
    else:
        row("P(NMAC)", lambda s: f"{100 * s['p_nmac']:.4g} %")
    row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["p_nmac_ci95"]))
    los = f"loss of separation (< {summary['d_safe']:.4g} m)"
    if n_aircraft > 2:  # the primary aircraft's; any pair's is in the per-aircraft table
        los = f"loss of sep., {primary} (< {summary['d_safe']:.4g} m)"
    row(los, lambda s: f"{100 * s['los_rate']:.4g} %")
    row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["los_rate_ci95"]))

    def stat(key: str, unit: str, q: str = "median") -> Callable[[Mapping[str, Any]], str]:
        def f(s: Mapping[str, Any]) -> str:
            d = s[key]
            if d["n"] == 0:
                return "-"
            return f"{d['min']:.3g} / {d[q]:.3g} / {d['mean']:.3g} {unit}"

        return f

    lines.append("")
    lines.append(f"{'(min / median / mean)':<34}")
    row("min separation d_sep", stat("min_d_sep", "m"))
    row("min |d_cpa| while closing", stat("min_abs_d_cpa", "m"))
    row("time to safety (v_closing < 0)", stat("time_threat", "s"))
    row("path length, GOAL episodes", stat("goal_path_length", "m"))
    row("time, GOAL episodes", stat("goal_time", "s"))
    crr = summary["crr"]
    lo, hi = summary["crr_ci95"]
    lines.append("")
    lines.append(
        ("CRR = P(NMAC, any pair | policy) / P(NMAC, any pair | baseline) = " if n_aircraft > 2
         else "CRR = P(NMAC|policy) / P(NMAC|baseline) = ")
        + ("undefined (no baseline NMAC)" if crr is None else f"{crr:.4g}")
        + f", 95 % interval {_fmt_ci(lo, hi, pct=False)} (conditional binomial)"
    )
    pn = summary["paired_nmac"]
    lines.append(
        f"paired NMACs: both {pn['both']}, policy only {pn['policy_only']}, baseline only "
        f"{pn['baseline_only']} (exact McNemar p = {pn['mcnemar_exact_p']:.3g})"
    )
    if "policy" in summary and summary["policy"]["worst"]:
        lines.append("")
        replay = summary.get("replay", "acas-marl render --seed SEED")
        lines.append(f"worst encounters of the policy (smallest separation); replay one with "
                     f"`{replay}`:")
        lines.append(f"  {'episode':>8} {'seed':>20} {'outcome':>10} {'min d_sep':>10}")
        for w in summary["policy"]["worst"][:5]:
            sep = "inf" if w["min_d_sep"] is None else f"{w['min_d_sep']:.2f}"
            lines.append(f"  {w['episode']:>8d} {w['seed']:>20d} {w['outcome']:>10} {sep:>8} m")
    return "\n".join(lines)



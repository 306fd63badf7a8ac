"""The text report that ``acas-marl evaluate`` prints."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any


def _fmt_ci(lo: float | None, hi: float | None, pct: bool = True) -> str:
    def f(x: float | None) -> str:
        if x is None:
            return "inf"
        return f"{100 * x:.3g} %" if pct else f"{x:.3g}"

    return f"[{f(lo)}, {f(hi)}]"


def format_report(summary: Mapping[str, Any]) -> str:
    """The outcome table and the headline numbers, as printed by ``acas-marl evaluate``."""
    runs = [(k, summary[k]) for k in ("policy", "baseline") if k in summary]
    n = summary["episodes"]
    lines = [
        f"scenario {summary['scenario']!r}, {n} encounters (seed {summary['seed']}), "
        f"policy {summary['policy_name']}, the same encounters for both runs",
        "",
        f"{'outcome':<12}" + "".join(f"{name:>22}" for name, _ in runs),
    ]
    for key in ("goal", "collision", "timeout"):
        cells = "".join(
            f"{s['outcomes'][key]:>12d} ({s['outcomes_pct'][key]:6.2f} %)" for _, s in runs
        )
        lines.append(f"{key.upper():<12}{cells}")
    lines.append("")

    def row(label: str, fn: Callable[[Mapping[str, Any]], str]) -> None:
        lines.append(f"{label:<34}" + "".join(f"{fn(s):>26}" for _, s in runs))

    row("P(NMAC)", lambda s: f"{100 * s['p_nmac']:.4g} %")
    row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["p_nmac_ci95"]))
    los = f"loss of separation (< {summary['d_safe']:.4g} m)"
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
        "CRR = P(NMAC|policy) / P(NMAC|baseline) = "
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



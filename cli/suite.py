"""The text ``selfassess evaluate --suite`` prints of a suite's summary
(:mod:`selfassess.executive.suite` runs it)."""

from __future__ import annotations

from typing import Any


def _interval(iv: list[float] | None) -> str:
    return "–" if iv is None else f"{iv[0]:.3f}–{iv[1]:.3f}"


def _entry_line(r: dict[str, Any]) -> str:
    tv95 = "–" if r["tv_noise_95"] is None else f"{r['tv_noise_95']:.3f}"
    return (f"{r['name']:<22} {r['expected_success']:.3f} ({_interval(r['posterior_interval'])})"
            f"  {r['successes']:>3}/{r['runs']:<3} {r['actual_success']:.3f} "
            f"({_interval(r['actual_interval'])}) "
            f"{'yes' if r['expected_inside_actual_interval'] else 'NO ':<4}"
            f"{r['failure_location_tv']:.3f} / {tv95}")


def _pooled_lines(pooled: dict[str, Any]) -> list[str]:
    fit, chi2 = pooled["logistic"], pooled["chi2"]
    if fit["slope"] is None:
        slope = f"no fit: {fit['reason']}"
    else:
        slope = (f"slope {fit['slope']:.3f} ({_interval(fit['slope_interval'])}), "
                 f"intercept {fit['intercept']:.3f} "
                 f"({fit['intercept_interval'][0]:.3f}–{fit['intercept_interval'][1]:.3f})")
    p_value = "–" if chi2["p_value"] is None else f"{chi2['p_value']:.3g}"
    return [f"Pooled: {pooled['successes']} successes in {pooled['runs']} runs against "
            f"{pooled['expected_successes']:.1f} expected",
            f"Brier score {pooled['brier']:.4f}; expected calibration error "
            f"{pooled['ece']['value']:.4f} ({pooled['ece']['binning']})",
            f"Logistic calibration: {slope}",
            f"Pooled chi-square {chi2['value']:.2f} on {chi2['df']} df, p = {p_value}"]


def suite_text(result: dict[str, Any]) -> str:
    """The summary as a table and the pooled measures, for a terminal."""
    head = (f"{'entry':<22} expected (posterior 95%)    actual (Wilson 95%)          inside "
            "TV / noise 95%")
    lines = [f"Suite {result['suite']}: {len(result['entries'])} entries", head,
             *(_entry_line(r) for r in result["entries"]), *_pooled_lines(result["pooled"])]
    if result["runs_cap"] is not None:
        lines.append(f"At most {result['runs_cap']} runs an entry (--suite-runs): a smoke "
                     "run, not the suite.")
    lines.append(f"Targets: {', '.join(f'{k} {v}' for k, v in result['targets'].items())}")
    lines.append(f"Figures and report: {', '.join(result['files'])}")
    return "\n".join(lines)

"""The calibration part of `affcli eval`: per channel, coverage, MACE, CRPS and sharpness of the raw
and of the recalibrated std on the evaluated tuples (affcli/evaluation/calibration.py), as
calibration.md / calibration.json and a reliability figure (observed vs claimed coverage)."""

from __future__ import annotations

import json
from pathlib import Path

from affcli.evaluation.calibration import IDENTITY, LEVELS, StdMap, channel_stats, fit_maps, meets_target, residuals
from affcli.io import atomic_savefig, atomic_write_text


def calibration(target, draws: int) -> dict | None:
    """{"scales": ..., "source": ..., "channels": {name: {"raw": stats, "recalibrated": stats}}} on the
    evaluation target's tuples, or None for a model without a std (knn, the MSE baselines). The
    factors are the checkpoint's own; a run saved before checkpoints stored them, but with
    validation rows, gets them fitted now on those rows (the same function training uses)."""
    s = target.session
    if not s.model.has_std:
        return None
    maps, source = {c: StdMap.from_json(v) for c, v in s.record.calibration.items()}, "the checkpoint's own"
    if not maps:
        maps = fit_maps(s.model, s.evaluator, s.device)
        source = ("fitted now, as training fits them, because the checkpoint predates stored maps" if maps
                  else "none: the run has no validation rows, so the std is not recalibrated")
    res = residuals(s.model, target.evaluator, target.set_name, s.device, draws,
                    n_obs=min(target.obs, target.evaluator.channels.T))
    seed = s.record.train.seed
    channels = {c: {"raw": channel_stats(r, IDENTITY, seed), "recalibrated": channel_stats(r, maps.get(c, IDENTITY), seed)}
                for c, r in res.items()}
    return {"maps": {c: m.to_json() for c, m in maps.items()}, "source": source, "draws": draws, "channels": channels}


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def calibration_markdown(cal: dict, meta: dict) -> str:
    units = meta["units"]
    lines = [f"# Calibration: {meta['model']} on {meta['scenario']} ({meta['split']} split)", "",
             f"Checkpoint `{meta['checkpoint']}`; every generated channel pooled over the input configurations that do "
             f"not give it, {cal['draws']} draws. Claimed coverage: 68.3 % (± 1 std), 95.4 % (± 2 std); target "
             "68 ± 5 % and 95 ± 3 %. Intervals: 95 % bootstrap over whole trajectories. Recalibration (normalised std s → "
             "factor · ref · (s / ref)^power): "
             f"{cal['source']}.", "",
             "| channel | std | factor, power | ± 1 std | ± 2 std | MACE | CRPS | sharpness | target |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c, both in cal["channels"].items():
        for kind, st in both.items():
            lo1, hi1 = st["coverage_1sd_ci"]
            lo2, hi2 = st["coverage_2sd_ci"]
            m = st["map"]
            lines.append(f"| {c} ({units.get(c, '')}) | {kind} | {m['factor']:.3g}, {m['power']:.2g} | {_pct(st['coverage_1sd'])} "
                         f"({100 * lo1:.0f}–{100 * hi1:.0f}) | {_pct(st['coverage_2sd'])} ({100 * lo2:.0f}–{100 * hi2:.0f}) | "
                         f"{st['mace']:.3f} | {st['crps']:.3g} | {st['sharpness']:.3g} | {'✓' if meets_target(st) else '✗'} |")
    return "\n".join(lines) + "\n"


def plot_calibration(cal: dict, path: Path) -> Path:
    """Reliability curves: observed vs claimed central-interval coverage, raw and recalibrated std,
    one panel per channel (the diagonal is perfect calibration)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(cal["channels"])
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.2), squeeze=False)
    for ax, c in zip(axes[0], names):
        ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls=":")
        for kind, style in (("raw", "--"), ("recalibrated", "-")):
            st = cal["channels"][c][kind]
            ax.plot(LEVELS, st["observed"], style, marker=".", label=f"{kind} (MACE {st['mace']:.3f})")
        ax.set(title=c, xlabel="claimed coverage", xlim=(0, 1), ylim=(0, 1))
        ax.legend(fontsize=7, loc="upper left")
    axes[0][0].set_ylabel("observed coverage")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path


def write_calibration(cal: dict, meta: dict, out: Path) -> list[Path]:
    atomic_write_text(out / "calibration.md", calibration_markdown(cal, meta))
    atomic_write_text(out / "calibration.json", json.dumps({**meta, **cal}, indent=1))
    return [out / "calibration.md", out / "calibration.json", plot_calibration(cal, out / "calibration.png")]

"""Tables, correlations and the picture of the forecaster leaderboard (:mod:`agents.forecaster_leaderboard`),
all computed from its ``results.json``.

* Rates pooled over scenes are over every scene's episodes (the same seeds in every scene), with
  Wilson 95 % intervals; p is the exact McNemar test against the constant-velocity entry on the
  same episodes (scene by scene, episodes paired).
* The **within-scene Spearman correlation** of a forecast metric with a closed-loop collision
  rate ranks the entries within each scene (average ranks for ties), centres each scene's ranks,
  and correlates the pooled centred ranks, so a scene's difficulty (which moves every entry
  together) does not count as agreement. Its 95 % interval is Fisher's z with the standard error
  sqrt(1.06 / (n - 3 - (g - 1))) of Fieller, Hartley and Pearson (1957) for Spearman's rho, n
  pairs in g scenes. The oracle (exact by construction) is left out; an entry enters a metric's
  correlation where the metric is defined.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import rankdata

from agents.stats import Z95, format_p, mcnemar_exact, wilson_interval
from crowdenv.ids import SCENE_TITLES

#: the closed-loop columns: (planner, pedestrian setting, title)
CLOSED_LOOP = (("mpc", "replay", "MPC, replay"), ("mpc", "reactive", "MPC, reactive"),
               ("contingency", "replay", "contingency, replay"),
               ("contingency", "reactive", "contingency, reactive"))
#: the forecast metrics correlated with the collision rate: (title, protocol, metric)
METRICS = (("offline ADE", "offline", "ade"), ("offline FDE", "offline", "fde"),
           ("offline (AMD+AMV)/2", "offline", "amd_amv"), ("offline KDE NLL", "offline", "kde"),
           ("online ADE", "online", "ade"), ("online FDE", "online", "fde"),
           ("online (AMD+AMV)/2", "online", "amd_amv"), ("online KDE NLL", "online", "kde"),
           ("online 90 % coverage error", "online", "cover90_error"))
SPEARMAN_SE_FACTOR = 1.06  #: Fieller, Hartley and Pearson (1957): var(atanh rho_s) ~ 1.06 / (n - 3)


def metric(cell: dict[str, Any], protocol: str, name: str) -> float | None:
    """A forecast metric of one entry on one scene: a key of the protocol's results, or
    ``amd_amv`` = (AMD + AMV) / 2, or ``cover90_error`` = |coverage of the 90 % region - 0.9|;
    ``None`` where undefined (the oracle, deterministic clouds)."""
    r = cell.get(protocol) or {}
    if r.get("exact"):
        return None
    if name == "amd_amv":
        amd, amv = r.get("amd"), r.get("amv")
        return None if amd is None or amv is None else 0.5 * (amd + amv)
    if name == "cover90_error":
        cover = r.get("cover90")
        return None if cover is None else abs(cover - 0.9)
    return r.get(name)


def outcomes(entry: dict[str, Any], scene: str, planner: str, setting: str, key: str) -> list[int]:
    """Per-episode 0/1 ``key`` (success, collision) of one closed-loop cell, in seed order."""
    return [int(c) for c in entry["scenes"][scene][f"{planner}_{setting}"]["per_episode"][key]]


def pooled_rate(entry: dict[str, Any], scenes: list[str], planner: str, setting: str,
                key: str) -> tuple[float, float, float]:
    """(rate, Wilson low, high) of ``key`` over the episodes of all ``scenes``."""
    x = [v for s in scenes for v in outcomes(entry, s, planner, setting, key)]
    lo, hi = wilson_interval(sum(x), len(x))
    return sum(x) / len(x), lo, hi


def paired_p(entry: dict[str, Any], reference: dict[str, Any], scenes: list[str], planner: str,
             setting: str, key: str) -> float | None:
    """Exact McNemar p of ``entry`` against ``reference`` on the same episodes of ``scenes``."""
    if entry is reference:
        return None
    a = [v for s in scenes for v in outcomes(entry, s, planner, setting, key)]
    b = [v for s in scenes for v in outcomes(reference, s, planner, setting, key)]
    return mcnemar_exact(a, b)[2]


def within_scene_spearman(groups: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, float] | None:
    """Spearman's rho of (x, y) pairs ranked within each group (see the module docstring), with
    its 95 % interval: ``{"rho", "lo", "hi", "n", "groups"}``; ``None`` without variation or with
    too few pairs for an interval."""
    xs, ys = [], []
    for x, y in groups:
        if len(x) < 2:
            continue
        rx, ry = rankdata(x), rankdata(y)  # average ranks for ties
        xs.append(rx - rx.mean())
        ys.append(ry - ry.mean())
    if not xs:
        return None
    x, y = np.concatenate(xs), np.concatenate(ys)
    n, g = len(x), len(xs)
    dof = n - 3 - (g - 1)
    denom = math.sqrt(float(x @ x) * float(y @ y))
    if denom == 0 or dof < 1:
        return None
    rho = float(x @ y) / denom
    z = math.atanh(max(min(rho, 1 - 1e-12), -1 + 1e-12))
    half = Z95 * math.sqrt(SPEARMAN_SE_FACTOR / dof)
    return {"rho": rho, "lo": math.tanh(z - half), "hi": math.tanh(z + half), "n": n, "groups": g}


def correlations(out: dict[str, Any]) -> dict[str, dict[str, dict[str, float] | None]]:
    """Metric title -> closed-loop title -> :func:`within_scene_spearman` of the metric with the
    collision rate, over the entries that are not exact by construction."""
    entries = [e for e in out["entries"] if e["clouds"] != "truth"]
    table: dict[str, dict[str, dict[str, float] | None]] = {}
    for title, protocol, name in METRICS:
        table[title] = {}
        for planner, setting, column in CLOSED_LOOP:
            groups = []
            for scene in out["scenes"]:
                pairs = [(metric(e["scenes"][scene], protocol, name),
                          e["scenes"][scene][f"{planner}_{setting}"]["collision"]) for e in entries]
                pairs = [(m, c) for m, c in pairs if m is not None]
                groups.append((np.array([m for m, _ in pairs]), np.array([c for _, c in pairs])))
            table[title][column] = within_scene_spearman(groups)
    return table


# --- markdown ----------------------------------------------------------------------------------
def _num(value: float | None, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _mean(values: list[float | None]) -> float | None:
    """The mean over scenes; ``None`` unless every scene has the value."""
    return None if not values or any(v is None for v in values) else float(np.mean(values))


def _reference(out: dict[str, Any]) -> dict[str, Any]:
    return next(e for e in out["entries"] if e["key"] == out["reference"])


def _forecast_cells(cells: list[dict[str, Any]]) -> list[str]:
    """Offline ADE/FDE, (AMD+AMV)/2, KDE; online ADE/FDE, (AMD+AMV)/2, KDE, coverage 50/90 %:
    each the mean of ``cells`` (one per scene)."""
    def m(protocol: str, name: str) -> float | None:
        return _mean([metric(c, protocol, name) for c in cells])

    def exact(protocol: str) -> bool:
        return all((c.get(protocol) or {}).get("exact") for c in cells)

    out = []
    for protocol in ("offline", "online"):
        if exact(protocol):
            out += ["0 / 0 (exact)", "-", "-"]
        else:
            out += [f"{_num(m(protocol, 'ade'))} / {_num(m(protocol, 'fde'))}", _num(m(protocol, "amd_amv")),
                    _num(m(protocol, "kde"))]
    if exact("online"):
        out.append("-")
    else:
        c50 = _mean([(c["online"] or {}).get("cover50") for c in cells])
        c90 = _mean([(c["online"] or {}).get("cover90") for c in cells])
        out.append(f"{_num(c50)} / {_num(c90)}")
    return out


FORECAST_HEAD = ("offline ADE / FDE [m]", "offline (AMD+AMV)/2", "offline KDE", "online ADE / FDE [m]",
                 "online (AMD+AMV)/2", "online KDE", "online coverage 50 / 90 %")


def summary_table(out: dict[str, Any], intervals: bool = True) -> str:
    """One row per entry: forecast metrics (means over scenes) and the closed-loop collision
    rates pooled over scenes (with intervals, and exact McNemar p against constant velocity)."""
    scenes, ref = out["scenes"], _reference(out)
    head = ["forecaster", *FORECAST_HEAD, *(f"collision, {t}" for _, _, t in CLOSED_LOOP)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in out["entries"]:
        cells = [e["label"], *_forecast_cells([e["scenes"][s] for s in scenes])]
        for planner, setting, _ in CLOSED_LOOP:
            rate, lo, hi = pooled_rate(e, scenes, planner, setting, "collision")
            text = f"{rate:.3f}"
            if intervals:
                text += f" [{lo:.3f}, {hi:.3f}]"
                p = paired_p(e, ref, scenes, planner, setting, "collision")
                text += "" if p is None else f" (p {format_p(p)})"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def scene_table(out: dict[str, Any], scene: str) -> str:
    """Every entry on one scene: the forecast metrics and each closed-loop cell's success /
    collision with Wilson intervals and the McNemar p of collision against constant velocity."""
    ref = _reference(out)
    head = ["forecaster", *FORECAST_HEAD, *(f"success / collision, {t}" for _, _, t in CLOSED_LOOP)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in out["entries"]:
        cells = [e["label"], *_forecast_cells([e["scenes"][scene]])]
        for planner, setting, _ in CLOSED_LOOP:
            c = e["scenes"][scene][f"{planner}_{setting}"]
            p = paired_p(e, ref, [scene], planner, setting, "collision")
            cells.append(f"{c['success']:.3f} [{c['success_lo']:.2f}, {c['success_hi']:.2f}] / "
                         f"{c['collision']:.3f} [{c['collision_lo']:.2f}, {c['collision_hi']:.2f}]"
                         + ("" if p is None else f" (p {format_p(p)})"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def correlation_table(out: dict[str, Any]) -> str:
    """Within-scene Spearman rho [95 % interval] of every forecast metric with each collision rate."""
    table = correlations(out)
    head = ["metric", *(f"collision, {t}" for _, _, t in CLOSED_LOOP)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for title, row in table.items():
        cells = [title]
        for _, _, column in CLOSED_LOOP:
            r = row[column]
            cells.append("-" if r is None
                         else f"{r['rho']:+.2f} [{r['lo']:+.2f}, {r['hi']:+.2f}] (n {r['n']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def budget_note(out: dict[str, Any]) -> str:
    """What one row holds and how it was measured."""
    return (f"Closed loop: {out['episodes']} episodes per scene, planner and setting (evaluation "
            f"windows, seeds {out['seed']}..{out['seed'] + out['episodes'] - 1}), pooled over the "
            f"{len(out['scenes'])} scenes. Offline: the Table-1 protocol (ADE/FDE best of 20 on every "
            f"test window; AMD/AMV and KDE NLL [nats] from 1000 samples on at most "
            f"{out['max_dist_scenes']} windows per scene). Online: the online protocol pooled over "
            f"at most {out['max_online_scenes']} annotation steps per scene (coverage of the 50 % / "
            f"90 % regions; calibrated: 0.50 / 0.90). Forecast metrics are means over scenes.")


def full_page(out: dict[str, Any], image: str | None = None, heading: str = "##") -> str:
    """The whole leaderboard: the summary, the correlations, the picture, one table per scene."""
    lines = [f"{heading} Forecasters ranked by the robot's safety", "", f"Run: `{out['command']}`.", "",
             budget_note(out) + " p: exact McNemar test of collision against constant velocity on the "
             "same episodes.", "", summary_table(out), "",
             f"{heading}# Does a better forecast metric mean a safer robot?", "",
             "Within-scene Spearman correlation (entries ranked within each scene; 95 % interval) of "
             "each forecast metric with the collision rate, the oracle left out: positive means the "
             "better (lower) metric goes with fewer collisions.", "", correlation_table(out), ""]
    if image:
        lines += [f"![forecast metrics against collision rates]({image})", ""]
    for scene in out["scenes"]:
        lines += [f"{heading}# {SCENE_TITLES.get(scene, scene)}", "", scene_table(out, scene), ""]
    return "\n".join(lines).rstrip()


def readme_table(out: dict[str, Any]) -> str:
    """The README's compact leaderboard: forecast metrics and pooled collision rates, no
    intervals (a short note, then the table)."""
    note = (f"Collision rates over {out['episodes']} episodes per scene, planner and setting, pooled over "
            f"the {len(out['scenes'])} scenes; forecast metrics are means over scenes, offline by the "
            "Table-1 protocol, online as the env sees people (coverage: calibrated at 0.50 / 0.90). "
            "Intervals, p, the correlations and every scene: docs/results.md.")
    return note + "\n\n" + summary_table(out, intervals=False)


# --- the picture ---------------------------------------------------------------------------
def plot(out: dict[str, Any], path: Path) -> None:
    """Forecast metrics (offline ADE, offline (AMD+AMV)/2, online KDE NLL, online 90 % coverage
    error) against the MPC's collision rate on replayed pedestrians, one point per entry and
    scene, coloured by scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [m for m in METRICS if m[0] in ("offline ADE", "offline (AMD+AMV)/2", "online KDE NLL",
                                               "online 90 % coverage error")]
    markers = "os^vDP*Xh<>"
    entries = [e for e in out["entries"] if e["clouds"] != "truth"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.0), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax, (title, protocol, name) in zip(axes[0], panels, strict=True):
        for si, scene in enumerate(out["scenes"]):
            for ei, e in enumerate(entries):
                x = metric(e["scenes"][scene], protocol, name)
                if x is None:
                    continue
                ax.scatter(x, e["scenes"][scene]["mpc_replay"]["collision"], color=colours(si),
                           marker=markers[ei % len(markers)], s=36,
                           label=e["label"] if si == 0 else None)
        ax.set_xlabel(title)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("collision rate, MPC on replayed pedestrians")
    handles = [plt.Line2D([], [], color=colours(i), marker="o", ls="", label=SCENE_TITLES.get(s, s))
               for i, s in enumerate(out["scenes"])]
    handles += [plt.Line2D([], [], color="k", marker=markers[i % len(markers)], ls="", label=e["label"])
                for i, e in enumerate(entries)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)

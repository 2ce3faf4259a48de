"""Score one or several runs and write JSON, tables and figures (what scripts/score_run.py does).

One run  -> OUT/score.json, score.txt, trajectories.png, ages.png, boxplots.png, animation.gif
Several  -> OUT/summary.json, summary.txt (per map and method), boxplots.png, and OUT/<k>_<method>_seed<seed>/ per run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .bag_reading import resolve_bag_dir
from .run_data import load_run
from .score_report import run_table, runs_table, summary_table, write_json
from .scoring import RunScore, method_summary, score_run


@dataclass
class ScoreOutputs:
    out_dir: Path
    scores: list[RunScore]
    json_path: Path
    table_path: Path
    figures: list[Path] = field(default_factory=list)
    table: str = ""


def default_out_dir(path: Path | str) -> Path:
    """<run>/score for a run directory (bag in <run>/bag), else <bag>_score next to the bag."""
    bag_dir, _ = resolve_bag_dir(path)
    if bag_dir.name == "bag":
        return bag_dir.parent / "score"
    return bag_dir.with_name(bag_dir.name + "_score")


def _score_one(path: Path, out: Path, figures: bool, animation: bool, max_frames: int) -> tuple[RunScore, list[Path], str]:
    from .animation import write_animation
    from .figures import ages_figure, metric_boxplots, trajectories_figure

    run = load_run(path, with_plans=animation)
    score = score_run(run)
    out.mkdir(parents=True, exist_ok=True)
    table = run_table(score)
    write_json(out / "score.json", score.to_dict())
    (out / "score.txt").write_text(table)
    made: list[Path] = []
    if figures:
        made.append(trajectories_figure(run, out / "trajectories.png"))
        made.append(ages_figure(run, score, out / "ages.png"))
        made.append(metric_boxplots([score], out / "boxplots.png"))
    if animation:
        made.append(write_animation(run, out / "animation.gif", max_frames=max_frames))
    return score, made, table


def score_paths(
    paths: Sequence[Path | str],
    out_dir: Path | str | None = None,
    *,
    figures: bool = True,
    animation: bool | None = None,
    max_frames: int = 120,
) -> ScoreOutputs:
    """Score `paths` (bag or run directories). `animation` defaults to on for one run, off for several."""
    paths = [Path(p) for p in paths]
    for p in paths:
        resolve_bag_dir(p)  # fail fast, before any work, on a missing or empty path
    if len(paths) == 1:
        out = Path(out_dir) if out_dir is not None else default_out_dir(paths[0])
        score, made, table = _score_one(paths[0], out, figures, True if animation is None else animation, max_frames)
        return ScoreOutputs(out, [score], out / "score.json", out / "score.txt", made, table)

    from .figures import metric_boxplots

    out = Path(out_dir) if out_dir is not None else Path("score_summary")
    scores: list[RunScore] = []
    made: list[Path] = []
    for k, p in enumerate(paths):
        # Score into a temporary name first: the method and seed are known only after reading the bag.
        tmp = out / f"{k:03d}"
        score, figs, _ = _score_one(p, tmp, figures, bool(animation), max_frames)
        final = out / f"{k:03d}_{score.method}_seed{score.seed}"
        if final.exists():
            import shutil

            shutil.rmtree(final)
        tmp.rename(final)
        made += [final / f.name for f in figs]
        scores.append(score)
    summary = method_summary(scores)
    table = runs_table(scores) + "\n" + summary_table(summary)
    json_path = write_json(out / "summary.json", {"runs": [s.to_dict() for s in scores], "by_map_method": summary})
    (out / "summary.txt").write_text(table)
    if figures:
        made.append(metric_boxplots(scores, out / "boxplots.png"))
    return ScoreOutputs(out, scores, json_path, out / "summary.txt", made, table)

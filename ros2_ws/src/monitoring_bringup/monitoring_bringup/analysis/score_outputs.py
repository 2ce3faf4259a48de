"""Score one or several runs and write JSON, tables and figures (what scripts/score_run.py does).

One run  -> OUT/score.json, score.txt, trajectories.png, ages.png, boxplots.png, animation.gif
Several  -> OUT/summary.json, summary.txt (per map and method), boxplots.png, and OUT/<k>_<method>_seed<seed>/ per run.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ellipsoid_map.errors import ConfigError

from ..bag.reader import resolve_bag_dir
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
    notes: list[str] = field(default_factory=list)  # e.g. a bag given twice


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


def unique_bags(paths: Sequence[Path | str]) -> tuple[list[Path], list[str]]:
    """The paths with each bag once (compared by resolved bag directory), and a note per duplicate."""
    seen: dict[Path, Path] = {}
    notes: list[str] = []
    for p in map(Path, paths):
        bag_dir, _ = resolve_bag_dir(p)  # fail fast, before any work, on a missing or empty path
        key = bag_dir.resolve()
        if key in seen:
            notes.append(f"note: {p} is the same bag as {seen[key]}; counted once")
        else:
            seen[key] = p
    return list(seen.values()), notes


@contextlib.contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A temporary directory next to `out` whose entries replace those of `out` only once all is written;
    on any error it is removed and `out` is as before."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write ({exc.strerror})") from None
    try:
        yield stage
        out.mkdir(exist_ok=True)
        for entry in sorted(stage.iterdir()):
            target = out / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write {exc.filename or ''} ({exc.strerror})") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def score_paths(
    paths: Sequence[Path | str],
    out_dir: Path | str | None = None,
    *,
    figures: bool = True,
    animation: bool | None = None,
    max_frames: int = 120,
) -> ScoreOutputs:
    """Score `paths` (bag or run directories, each bag once). `animation` defaults to on for one run,
    off for several.  Nothing appears in OUT unless every run was scored (see `staged`)."""
    if max_frames < 1:
        raise ConfigError(f"--max-frames {max_frames}: must be at least 1")
    paths, notes = unique_bags(paths)
    if len(paths) == 1:
        out = Path(out_dir) if out_dir is not None else default_out_dir(paths[0])
        with staged(out) as stage:
            score, made, table = _score_one(paths[0], stage, figures, True if animation is None else animation,
                                            max_frames)
        return ScoreOutputs(out, [score], out / "score.json", out / "score.txt", _moved(made, stage, out), table,
                            notes)

    from .figures import metric_boxplots

    out = Path(out_dir) if out_dir is not None else Path("score_summary")
    scores: list[RunScore] = []
    made = []
    with staged(out) as stage:
        for k, p in enumerate(paths):
            # Score into a temporary name first: the method and seed are known only after reading the bag.
            tmp = stage / f"{k:03d}"
            score, figs, _ = _score_one(p, tmp, figures, bool(animation), max_frames)
            final = stage / f"{k:03d}_{score.method}_seed{score.seed}"
            tmp.rename(final)
            made += [final / f.name for f in figs]
            scores.append(score)
        summary = method_summary(scores)
        table = runs_table(scores) + "\n" + summary_table(summary)
        write_json(stage / "summary.json", {"runs": [s.to_dict() for s in scores], "by_map_method": summary})
        (stage / "summary.txt").write_text(table)
        if figures:
            made.append(metric_boxplots(scores, stage / "boxplots.png"))
    return ScoreOutputs(out, scores, out / "summary.json", out / "summary.txt", _moved(made, stage, out), table,
                        notes)


def _moved(files: list[Path], stage: Path, out: Path) -> list[Path]:
    return [out / f.relative_to(stage) for f in files]

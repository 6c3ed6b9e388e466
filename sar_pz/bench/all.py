"""Every benchmark, in one report.

    sar-pz bench all --out DIR [--quick] [--sections paper,scale,throughput,extraction,trust[,ladder]]
                     [--runs N] [--episodes N] [--sb3-runs N] [--sb3-steps N] [--workers N]
                     [--seed S] [--backend local|ray] [--address ADDR]

(also ``python -m sar_pz.bench.all ...``). Writes ``DIR/report.md`` (markdown), ``DIR/report.json``
(every section's JSON document) and the PNGs (``DIR/paper/``, ``DIR/scale/``):

* ``paper``: Table I and the Fig. 2 curves of `sar_pz.bench.paper`, the four tabular arms and the
  four SB3 arms (`baselines`), both reward modes;
* ``scale``: the same arms on a generated 24 x 24 world with 3 victims and 4 informants
  (`sar_pz.bench.scale`), dense reward;
* ``throughput``: env steps per second (`sar_pz.bench.throughput`);
* ``extraction``: extraction accuracy and latency (`sar_pz.bench.extraction`, when present);
* ``trust``: the trust experiment (`sar_pz.bench.trust`, when present);
* ``ladder`` (only when named): generated worlds of growing size (`sar_pz.bench.ladder`).

``--quick`` runs a reduced budget (under two minutes on two cores; CI runs it): the tabular
arms 10 runs x 300 episodes (paper) and 4 x 300 (scale), the SB3 arms 1 run of at most 3000
(paper) / 2000 (scale) steps, and the quick throughput, extraction and trust runs.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sar_pz.baselines import SB3_ARMS
from sar_pz.bench.backend import check_backend
from sar_pz.bench.jsonsafe import json_safe, write_json

SECTIONS = ("paper", "scale", "throughput", "extraction", "trust")
OPTIONAL_SECTIONS = ("ladder",)  # only when named in --sections (the ladder's quick form adds about 30 s)
PAPER_ARMS = ("flat", "flat-att", "hrl", "hrl-att") + SB3_ARMS


def run(out: str, quick: bool = False, sections=SECTIONS, runs: int | None = None, episodes: int | None = None,
        sb3_runs: int | None = None, sb3_steps: int | None = None, workers: int = 2, seed: int = 0,
        backend: str = "local", address: str | None = None, progress: bool = True,
        log: Callable[[str], None] = print) -> dict:
    """Run the chosen sections and write ``report.md`` / ``report.json`` under `out`."""
    unknown = [s for s in sections if s not in SECTIONS + OPTIONAL_SECTIONS]
    if unknown:
        raise ValueError(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS + OPTIONAL_SECTIONS)}")
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    b = _Budget(out_dir, quick, runs, episodes, sb3_runs, sb3_steps, workers, seed, backend, address, progress, log)
    t0 = time.perf_counter()
    doc: dict[str, Any] = {"quick": quick, "sections": {}, "timings_s": {}}
    md = [f"# sar-pz benchmark report{' (quick budget)' if quick else ''}", ""]
    for name, section in _SECTIONS.items():  # in the report's order
        if name in sections:
            t = time.perf_counter()
            log(f"== {name}")
            try:
                res, lines = section(b)
            finally:
                doc["timings_s"][name] = round(time.perf_counter() - t, 2)
            doc["sections"][name] = res
            md += lines
    doc["wall_s"] = round(time.perf_counter() - t0, 2)
    md += ["## Timings", "", "| section | wall s |", "|---|---|"]
    md += [f"| {k} | {v:.1f} |" for k, v in doc["timings_s"].items()] + [f"| total | {doc['wall_s']:.1f} |", ""]
    (out_dir / "report.md").write_text("\n".join(md))
    write_json(out_dir / "report.json", doc)
    log(f"report: {out_dir / 'report.md'} ({doc['wall_s']:.1f} s)")
    return doc


@dataclass(frozen=True)
class _Budget:
    """What every section of `run` is run with."""

    out_dir: Path
    quick: bool
    runs: int | None
    episodes: int | None
    sb3_runs: int | None
    sb3_steps: int | None
    workers: int
    seed: int
    backend: str
    address: str | None
    progress: bool
    log: Callable[[str], None]


Section = tuple[dict, list[str]]  # a section's JSON document and its lines of the report


def _paper(b: _Budget) -> Section:
    from sar_pz.bench import paper

    r = b.runs or (paper.QUICK_RUNS if b.quick else 50)
    e = b.episodes or (paper.QUICK_EPISODES if b.quick else 1500)
    s3 = b.sb3_runs or (paper.QUICK_SB3_RUNS if b.quick else r)
    res = paper.run(list(PAPER_ARMS), "both", r, e, "paper", None, str(b.out_dir / "paper"), b.workers, 2, b.seed,
                    "oracle", progress=b.progress, log=b.log, backend=b.backend, address=b.address,
                    sb3_steps=b.sb3_steps, sb3_runs=s3, sb3_max_steps=paper.QUICK_SB3_STEPS if b.quick else None)
    md = ["## The paper benchmark (Table I, Fig. 2), with the SB3 arms", "",
          f"Paper scenario, both reward modes; tabular arms {r} runs x {e} episodes; SB3 arms {s3} runs of "
          f"{res['config']['sb3_budget']} environment steps ({res['config']['sb3_budget_source']}). "
          "Steps and collisions are those of each run's greedy episode; avg. reward is the mean return over "
          "the learning curve (for the SB3 arms: over the episodes they completed, at most "
          f"{e}).", "", res["table"]]
    return res, md + _images(b.out_dir, res, "paper")


def _scale(b: _Budget) -> Section:
    from sar_pz.bench import scale

    kw = dict(scale.QUICK) if b.quick else {"runs": 10, "episodes": 1500, "sb3_runs": scale.SB3_RUNS, "sb3_max_steps": None}
    kw.update({k: v for k, v in (("runs", b.runs), ("episodes", b.episodes), ("sb3_runs", b.sb3_runs)) if v})
    res = scale.run(arms=scale.DEFAULT_ARMS, reward="dense", out=str(b.out_dir / "scale"), workers=b.workers,
                    seed=b.seed, backend=b.backend, address=b.address, sb3_steps=b.sb3_steps, progress=b.progress,
                    log=b.log, **kw)
    w = res["world"]
    md = ["## A larger world: generated 24 x 24, 3 victims, 4 informants", "",
          f"`{res['config']['scenario']}`: {w['tabular_states']} tabular states x 14 actions; the networks see "
          f"{w['obs_language']} floats (cell one-hot, held types, saved victims, 3 fact channels per cell); "
          f"episodes end after {w['max_cycles']} steps. Dense reward; tabular arms {kw['runs']} runs x "
          f"{kw['episodes']} episodes ({res['train_s']:.1f} s for all of them); SB3 arms "
          f"{res['config']['sb3_runs']} runs of {res['config']['sb3_budget']} steps ({res['sb3_s']:.1f} s).",
          "", res["table"]]
    return res, md + _images(b.out_dir, res, "scale")


def _ladder(b: _Budget) -> Section:
    from sar_pz.bench import ladder

    lq = ladder.QUICK if b.quick else {"sizes": ladder.SIZES, "maps_per_size": 3, "runs": b.runs or 10}
    res = ladder.run(lq["sizes"], lq["maps_per_size"], 0, ladder.TABULAR_ARMS, lq["runs"], "dense", "scaled", None,
                     str(b.out_dir / "ladder"), b.workers, b.seed, b.backend, b.address, progress=b.progress,
                     log=b.log)
    md = ["## The ladder: generated worlds of growing size", "",
          f"`sar-pz bench ladder`: sizes {', '.join(map(str, lq['sizes']))}, {lq['maps_per_size']} maps per size, "
          f"{lq['runs']} runs per arm and map, dense reward, preset `scaled`; budget "
          f"{res['config']['budget_rule']}.", "", res["table"]]
    return res, md + _images(b.out_dir, res, "ladder")


def _throughput(b: _Budget) -> Section:
    from sar_pz.bench import throughput

    res = throughput.run(quick=b.quick)
    return res, ["## Environment throughput", "", "```", throughput.format_table(res), "```", ""]


def _extraction(b: _Budget) -> Section:
    res = _optional("sar_pz.bench.extraction", b.quick)
    md = ["## Extraction accuracy and latency", ""]
    if res.get("available") is False:
        return res, md + [f"Not available: {res['reason']}", ""]
    return res, md + ["```", _extraction_table(res), "```", ""]


def _trust(b: _Budget) -> Section:
    argv = (["--quick"] if b.quick else []) + ["--workers", str(b.workers), "--seed", str(b.seed),
                                               "--out", str(b.out_dir / "trust")] + ([] if b.progress else ["--no-progress"])
    res = _optional("sar_pz.bench.trust", b.quick, argv)
    md = ["## The trust experiment", ""]
    if res.get("available") is False:
        return res, md + [f"Not available: {res['reason']}", ""]
    return res, md + [_trust_markdown(res), ""] + [f"![{p.stem}](trust/{p.name})\n"
                                                     for p in sorted((b.out_dir / "trust").glob("*.png"))]


# The sections in the report's order (the ladder, optional, after the scale section).
_SECTIONS: dict[str, Callable[[_Budget], Section]] = {
    "paper": _paper, "scale": _scale, "ladder": _ladder, "throughput": _throughput, "extraction": _extraction,
    "trust": _trust}


def _images(out_dir: Path, res: dict, sub: str) -> list[str]:
    lines = []
    for f in res.get("files", []):
        p = Path(f)
        if p.suffix == ".png":
            lines += [f"![{p.stem}]({sub}/{p.name})", ""]
    return lines


def _optional(module: str, quick: bool, argv: list[str] | None = None) -> dict:
    """The section of a benchmark module that may fail here (a missing extra, say: then why):
    its command line (``main_args(build_parser().parse_args(argv))``) when given `argv` and it has
    one, else ``run(quick=...)``."""
    try:
        mod = importlib.import_module(module)
        if argv is not None and hasattr(mod, "main_args") and hasattr(mod, "build_parser"):
            return mod.main_args(mod.build_parser().parse_args(argv))
        return mod.run(quick=quick)
    except Exception as err:  # a broken optional section must not sink the report
        return {"available": False, "reason": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(limit=5)}


def _trust_markdown(res: dict) -> str:
    try:
        from sar_pz.bench.trust import markdown

        return markdown(res)
    except Exception:
        return "```\n" + json.dumps(json_safe(res), indent=2)[:4000] + "\n```"


def _extraction_table(res: dict) -> str:
    try:
        from sar_pz.bench.extraction import _table

        return _table(res)
    except Exception:
        keep = {k: v for k, v in res.items() if k != "errors"}
        return json.dumps(json_safe(keep), indent=2)[:4000]


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    from sar_pz.bench import scale
    from sar_pz.bench.options import add_backend_options, add_sb3_options

    p = parser or argparse.ArgumentParser(prog="sar-pz bench all", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="directory of report.md, report.json and the PNGs")
    p.add_argument("--quick", action="store_true", help="a reduced budget, for CI (every section, fewer runs and episodes)")
    p.add_argument("--sections", default=",".join(SECTIONS), help="comma-separated (default: %(default)s)")
    p.add_argument("--runs", type=int, help="tabular runs per arm (default: 50 paper / 10 scale; quick 10 / 4)")
    p.add_argument("--episodes", type=int, help="episodes per tabular run (default 1500; quick 300)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    add_sb3_options(p, runs_default=f"--runs in paper, {scale.SB3_RUNS} in scale")
    add_backend_options(p)
    p.add_argument("--no-progress", action="store_true")
    return p


def main_args(args: argparse.Namespace) -> dict:
    for name in ("runs", "episodes", "sb3_runs", "sb3_steps"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be at least 1")
    if args.workers < 1:
        raise ValueError("--workers must be at least 1")
    check_backend(args.backend, args.address)
    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    return run(args.out, args.quick, sections, args.runs, args.episodes, args.sb3_runs, args.sb3_steps, args.workers,
               args.seed, args.backend, args.address, progress=not args.no_progress)


if __name__ == "__main__":
    main_args(build_parser().parse_args(sys.argv[1:]))

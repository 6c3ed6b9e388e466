"""The ``sar-pz`` command line.

    sar-pz demo [--scenario NAME|PATH] [--reward dense|sparse] [--episodes N] [--language ...] [--out DIR]
    sar-pz play [--scenario NAME|PATH] [--seat J] [--checkpoint FILE.npz] [--language embedded|ollama]
    sar-pz serve [--scenario paper] [--seats informant_2[,...]] [--sessions N] [--host 127.0.0.1] [--port 8765]
                 [--transcripts DIR] [--reply-seconds 30] [--step-seconds 0.5] [--checkpoint PATH] [--language embedded]
    sar-pz scenario show NAME|PATH [--format json|ansi|png] [--out FILE]
    sar-pz scenario generate ROWS COLS [--seed N] [--victims N] [--informants N] [--robots N] [--generator 1|2]
                             [--out FILE]
    sar-pz validate PATH|NAME
    sar-pz serve --study FILE.yaml [--host ...] [--port ...] [--transcripts DIR] [--step-seconds ...]
    sar-pz study validate FILE.yaml | study export DIR --out OUT
    sar-pz levels [--format table|json]
    sar-pz datasets create --level NAME --size N --policy expert|medium|random --episodes K --out DIR [--seed S]
                           [--epsilon E] [--map-seed train|test|INT] [--overwrite] [--no-progress]
    sar-pz report [--results DIR] [--out DIR]
    sar-pz bench paper [...] | bench scale [...] | bench ladder [...] | bench trust [...] | bench fuzz [--n N]
    sar-pz bench expert [--levels ...] [--sizes ...] [--robots 1,2,4] [--quick] [--json FILE]
    sar-pz bench extraction [--set all|dev|ood|heldout|synthetic|real|real_tuned] [--backend embedded|ollama]
    sar-pz bench all --out DIR [--quick] [--backend local|ray]
    sar-pz bench throughput [--quick] [--check] [--floor 0.7]
    sar-pz bench tune --arm ppo|a2c|dqn|maskable-ppo [--world paper|generated] [--write]
    sar-pz extract [--scenario NAME|PATH | --knowledge FILE.json [--grid ROWS COLS]] [--backend embedded|ollama]
                   [--json] [TEXT]

Exit codes: 0 success, 2 bad input (a one-line ``sar-pz: error: ...`` message), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import traceback
import warnings
from pathlib import Path
from typing import Any, Iterator, Sequence

from sar_pz import scenarios
from sar_pz.extras import MissingExtra, missing_extra, require


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for every other bad input
        raise UsageError(f"{self.prog}: {message}")


def _scenario(spec: str) -> scenarios.Scenario:
    try:
        return scenarios.load(spec)
    except scenarios.ScenarioError as err:
        raise UsageError(str(err)) from None


# -- sar-pz demo -----------------------------------------------------------------------------

def cmd_demo(args: argparse.Namespace) -> int:
    """Train HRL with and without attention through the env, with language in the loop."""
    from sar_pz.demo import run_demo

    sc = _scenario(args.scenario)
    if args.reward not in sc.rewards:
        raise UsageError(f"--reward {args.reward}: scenario {sc.name!r} has {', '.join(sorted(sc.rewards))}")
    if args.episodes < 1:
        raise UsageError("--episodes must be at least 1")
    run_demo(sc, reward=args.reward, out=Path(args.out), episodes=args.episodes, language=args.language,
             seed=args.seed)
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    from sar_pz.play import play
    from sar_pz.robot.checkpoint import CheckpointError

    try:
        play(_scenario(args.scenario), seat=args.seat, checkpoint=args.checkpoint, language=args.language)
    except (CheckpointError, ValueError) as err:
        raise UsageError(str(err)) from None
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    """People take informant seats from a browser (`sar_pz.serve`); bad input or a missing
    ``serve`` extra exits 2."""
    from sar_pz.robot.checkpoint import CheckpointError
    from sar_pz.serve import main_args

    try:
        return main_args(args)
    except (CheckpointError, ValueError, scenarios.ScenarioError) as err:
        raise UsageError(" ".join(str(err).split())) from None


def cmd_bench(args: argparse.Namespace) -> int:
    """``sar-pz bench <name>``: the module's `main_args`; bad input exits 2."""
    import importlib

    module = {"explore": "exploration"}.get(args.bench, args.bench)
    main_args = importlib.import_module(f"sar_pz.bench.{module}").main_args
    _check_outputs(getattr(args, "out", None), getattr(args, "json_path", None) or getattr(args, "json", None))
    try:
        result = main_args(args)
    except (ValueError, ImportError, scenarios.ScenarioError) as err:
        raise UsageError(" ".join(str(missing_extra(err) or err).split())) from None
    json_path = getattr(args, "json_path", None) or getattr(args, "json", None)
    if json_path:
        from sar_pz.bench.record import stamp

        stamp(json_path, args.bench, args.argv)
    return result if isinstance(result, int) else 0  # fuzz and extraction return 1 on a failure


def cmd_report(args: argparse.Namespace) -> int:
    """``sar-pz report``: the results pages of the docs, regenerated from the result files."""
    from sar_pz.bench.record import report

    try:
        report(Path(args.results), Path(args.out))
    except ValueError as err:
        raise UsageError(str(err)) from None
    return 0


def cmd_levels(args: argparse.Namespace) -> int:
    """``sar-pz levels``: the ladder of `sar_pz.levels`, as a table or as JSON."""
    from sar_pz import levels

    if args.format == "json":
        print(json.dumps(levels.as_json(), indent=2))
        return 0
    rows = [(lv.name, lv.ids[0], ", ".join(map(str, lv.sizes)), f"1-{lv.max_robots}", lv.language,
             "; ".join(lv.skills)) for lv in levels.LEVELS]
    head = ("level", "id", "sizes", "robots", "language", "adds")
    widths = [max(len(r[k]) for r in rows + [head]) for k in range(len(head))]
    for r in [head] + rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())
    print(f"map seeds: train {levels.TRAIN_SEEDS.start}..{levels.TRAIN_SEEDS.stop - 1}, "
          f"test {levels.TEST_SEEDS.start}..{levels.TEST_SEEDS.stop - 1} (Paper: one fixed map, 0); "
          "--format json lists them")
    return 0


def _map_seed(text: str) -> str | int:
    if text in ("train", "test"):
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected train, test or an integer, got {text!r}") from None


def cmd_datasets(args: argparse.Namespace) -> int:
    """``sar-pz datasets create``: a Minari dataset of a level (`sar_pz.datasets.create`)."""
    from sar_pz import datasets

    if args.epsilon is not None and args.policy != "medium":
        raise UsageError("datasets create: --epsilon is the medium policy's (its chance of a random action)")
    _check_outputs(args.out, None)
    try:
        name = datasets.create(args.level, args.size, args.policy, args.episodes, args.out, seed=args.seed,
                               map_seed=args.map_seed, progress=not args.no_progress, overwrite=args.overwrite,
                               **({} if args.epsilon is None else {"epsilon": args.epsilon}))
    except (ValueError, FileExistsError) as err:
        raise UsageError(f"datasets create: {err}") from None
    print(name)
    print(f"wrote {Path(args.out) / name}")
    return 0


# -- sar-pz scenario ... ---------------------------------------------------------------------

def cmd_show(args: argparse.Namespace) -> int:
    sc = _scenario(args.scenario)
    if args.format == "json":
        text = scenarios.as_json(sc)
        _emit(text, args.out)
    elif args.format == "ansi":
        from sar_pz.render import render_ansi, scenario_frame

        _emit(render_ansi(scenario_frame(sc, show_truth=True), color=args.out is None and sys.stdout.isatty()), args.out)
    else:
        from sar_pz.render import render_rgb, scenario_frame

        require("plots", "PIL")
        from PIL import Image

        out = args.out or f"{sc.name}.png"
        Image.fromarray(render_rgb(scenario_frame(sc, show_truth=True))).save(out)
        print(f"wrote {out}")
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    try:
        sc = scenarios.generate(args.rows, args.cols, seed=args.seed, n_victims=args.victims,
                                n_informants=args.informants, n_robots=args.robots, generator=args.generator)
    except (ValueError, scenarios.ScenarioError) as err:
        raise UsageError(str(err)) from None
    _emit(scenarios.as_json(sc), args.out)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a scenario file, or a built-in scenario by name (``sar-pz validate paper``), read as
    every other command reads it (`scenarios.load`: a built-in name wins over a file of that name)."""
    try:
        sc = scenarios.load(args.path)
        _check_kinds(sc)
    except scenarios.ScenarioError as err:  # a file-level error names the file already
        raise UsageError(str(err) if err.field == "file" else f"{args.path}: {err}") from None
    print(f"ok: {sc.name} ({sc.rows} x {sc.cols}, {sc.n_robots} robot(s), {len(sc.victims)} victim(s), "
          f"{sc.n_informants} informant(s), order {'-'.join(sc.info_order)})")
    return 0


def _check_kinds(sc: scenarios.Scenario) -> None:
    import informants
    from sar_pz.wrappers import make_script

    known = informants.available()
    for j, seat in enumerate(sc.informants):
        if seat.kind not in known:
            raise scenarios.ScenarioError(f"informants[{j}].kind",
                                          f"unknown informant kind {seat.kind!r}; available: {', '.join(known)}")
        try:  # the parameters: build the script as the env would
            make_script(sc, j)
        except (TypeError, ValueError) as err:
            raise scenarios.ScenarioError(f"informants[{j}].params", " ".join(str(err).split())) from None


def cmd_study(args: argparse.Namespace) -> int:
    """``sar-pz study validate FILE`` (a study file of ``serve --study``) and ``sar-pz study
    export DIR --out OUT`` (its tables); bad input exits 2 with one line."""
    if args.action == "validate":
        from sar_pz.serve.study import StudyError, load

        try:
            spec = load(args.file)
        except StudyError as err:
            raise UsageError(str(err)) from None
        print(f"ok: study {spec.name}: scenario {spec.scenario.name}, people at "
              f"{', '.join(f'informant_{j}' for j in spec.seats)}, robots {', '.join(spec.robots)} "
              f"({spec.assignment}), {spec.rounds} round(s), {len(spec.steps())} steps")
        return 0
    from sar_pz.serve.export import ExportError, export

    try:
        written = export(args.dir, args.out)
    except ExportError as err:
        raise UsageError(str(err)) from None
    for name, rows in written.items():
        print(f"wrote {Path(args.out) / name} ({rows} rows)")
    return 0


# -- sar-pz extract -------------------------------------------------------------------------

def cmd_extract(args: argparse.Namespace) -> int:
    """Ground utterances into facts: TEXT, or standard input one utterance per line; one JSON
    array of facts per input line, in order (``[]`` for an empty line or nothing grounded)."""
    if args.scenario is not None and args.knowledge is not None:
        raise UsageError("extract: give --scenario or --knowledge, not both")
    if args.grid is not None and args.knowledge is None:
        raise UsageError("extract: --grid needs --knowledge")
    if args.grid is not None and not all(1 <= v <= 100_000 for v in args.grid):
        raise UsageError("extract: --grid ROWS COLS must be integers in 1..100000")
    from sar_pz.language import KnowledgeError, load_knowledge, make_extractor

    try:
        if args.knowledge is not None:
            from sar_pz.language.knowledge import KnowledgeBase

            kb = KnowledgeBase.from_file(args.knowledge, tuple(args.grid) if args.grid else None)
        else:
            kb = load_knowledge(_scenario(args.scenario or "paper"))
    except KnowledgeError as err:
        raise UsageError(f"extract: {err}") from None
    try:
        extractor = make_extractor(args.backend, knowledge=kb)
    except (ImportError, ModuleNotFoundError) as err:
        raise UsageError(f"extract: the {args.backend} backend is not available ({err})") from None
    except (KnowledgeError, ValueError, TypeError, RuntimeError, OSError) as err:
        raise UsageError(f"extract: cannot start the {args.backend} backend: {' '.join(str(err).split())[:300]}") from None

    def one(text: str) -> str:
        text = text.rstrip("\r\n")
        facts: list = []
        if text.strip():
            try:
                facts = extractor.extract(text)
            except Exception:  # a backend must never take the pipe down
                facts = []
        return json.dumps(facts, ensure_ascii=True)

    if args.text is not None:
        print(one(args.text), flush=True)
        return 0
    stream = sys.stdin.buffer if hasattr(sys.stdin, "buffer") else None
    if stream is None:
        for line in sys.stdin:
            sys.stdout.write(one(line) + "\n")
            sys.stdout.flush()
        return 0
    for raw in iter(stream.readline, b""):
        line = raw.decode("utf-8", errors="replace")
        sys.stdout.write(one(line) + "\n")
        sys.stdout.flush()
    return 0


def _check_outputs(out_dir: str | None, out_file: str | None) -> None:
    """Fail at once (exit 2) on output paths a long run could not write at its end."""
    if out_dir and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise UsageError(f"--out {out_dir}: exists and is not a directory")
    if out_file and Path(out_file).is_dir():
        raise UsageError(f"--json {out_file}: is a directory")


def _emit(text: str, out: str | None) -> None:
    if out:
        Path(out).write_text(text + ("" if text.endswith("\n") else "\n"))
        print(f"wrote {out}")
    else:
        print(text)


# -- wiring ----------------------------------------------------------------------------------

# `sar-pz bench <name>`: the module of `sar_pz.bench` whose build_parser() fills it, and its help.
BENCHMARKS = [
    ("paper", "paper", "reproduce the paper's Table I and Fig. 2 (tabular and SB3 arms)"),
    ("trust", "trust", "attention arms against truthful, unreliable and lying informants"),
    ("scale", "scale", "every arm on a generated 24 x 24 world"),
    ("ladder", "ladder", "tabular (and deep) arms on generated worlds of growing size"),
    ("expert", "expert", "the levels' reference rows: the expert and random on every test map, tabular arms on a few"),
    ("levels", "levels", "deep baselines on the levels (PPO, SB3 DQN / MaskablePPO, BC, BC -> PPO), reported with rliable"),
    ("reading", "reading", "a reading agent (language='tokens') against agents given facts, on held-out wording and decoys"),
    ("all", "all", "every benchmark in one report (markdown, PNGs, JSON)"),
    ("fuzz", "fuzz", "random and hostile utterances through the extractor"),
    ("extraction", "extraction", "the extractor's accuracy on the labelled sets, its latency and cold start"),
    ("tune", "tune", "tune a deep arm with Optuna (RL Baselines3 Zoo style)"),
    ("explore", "exploration", "how far random exploration gets on the paper map"),
    ("throughput", "throughput", "env and trainer speed, each as a ratio to a reference measured alongside"),
    ("marl", "marl", "MAPPO, IPPO, QMIX and VDN on the multi-robot levels through BenchMARL (the benchmarl extra)"),
    ("serve", "serve", "load test of sar-pz serve: N sessions x M bot seats over loopback"),
]


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sar-pz", description="Language-guided search and rescue (PettingZoo).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    d = sub.add_parser("demo", help="run the default scenario offline and report what happened")
    d.add_argument("--scenario", default="paper", help="built-in name or JSON path (default: paper)")
    d.add_argument("--reward", default="dense", help="reward table of the scenario (dense or sparse)")
    d.add_argument("--out", default="out/demo", help="directory for the PNG and GIFs (default: out/demo)")
    d.add_argument("--episodes", type=int, default=1500, help="training episodes per arm (default: 1500)")
    d.add_argument("--language", default="embedded", choices=("embedded", "ollama", "oracle", "none"),
                   help="how the robot grounds what it hears (default: embedded, offline)")
    d.add_argument("--seed", type=int, default=0, help="seed of the training runs and the episodes (default: 0)")
    d.set_defaults(func=cmd_demo)

    pl = sub.add_parser("play", help="take an informant's seat and talk to the robot")
    pl.add_argument("--scenario", default="paper", help="built-in name or scenario JSON path (default: paper)")
    pl.add_argument("--seat", type=int, help="informant seat to take (default: the last one)")
    pl.add_argument("--checkpoint", help="a trained robot (.npz); default: train one now")
    pl.add_argument("--language", default="embedded", choices=("embedded", "ollama"),
                    help="the extractor that grounds what you type (default: embedded, offline; the language extra)")
    pl.set_defaults(func=cmd_play)

    from sar_pz.serve import build_parser as serve_parser

    serve_parser(sub.add_parser("serve", help="people take informant seats from a browser (the serve extra)")
                 ).set_defaults(func=cmd_serve)

    s = sub.add_parser("scenario", help="show or generate scenarios")
    ssub = s.add_subparsers(dest="action", required=True, parser_class=_Parser)
    show = ssub.add_parser("show", help="print a scenario as JSON or a map, or save a PNG")
    show.add_argument("scenario", help="built-in name (" + ", ".join(scenarios.builtin_names()) + ") or JSON path")
    show.add_argument("--format", choices=("json", "ansi", "png"), default="ansi",
                      help="ansi: the map as text (default); json: the scenario file; png: a picture (the plots extra)")
    show.add_argument("--out", help="write to this file instead of standard output")
    show.set_defaults(func=cmd_show)
    gen = ssub.add_parser("generate", help="print a procedurally generated, solvable scenario")
    gen.add_argument("rows", type=int, help="grid rows")
    gen.add_argument("cols", type=int, help="grid columns")
    gen.add_argument("--seed", type=int, default=0, help="layout seed (default: 0)")
    gen.add_argument("--victims", type=int, default=1, help="victims (default: 1)")
    gen.add_argument("--informants", type=int, default=3, help="informants, one per information type, 1-6 (default: 3)")
    gen.add_argument("--robots", type=int, default=1, help="robots, 1-16 (default: 1)")
    gen.add_argument("--generator", type=int, choices=(1, 2), default=2,
                     help="map layout version: 2 (default) keeps every start's neighbours free of ditches; "
                          "1 reproduces the maps of sar-pz 0.1.0")
    gen.add_argument("--out", help="write to this file instead of standard output")
    gen.set_defaults(func=cmd_generate)

    b = sub.add_parser("bench", help="benchmarks: the paper's experiment, a larger world, the full report")
    bsub = b.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    import importlib

    for name, module, help_text in BENCHMARKS:
        fill = importlib.import_module(f"sar_pz.bench.{module}").build_parser
        fill(bsub.add_parser(name, help=help_text)).set_defaults(func=cmd_bench)

    v = sub.add_parser("validate", help="check a scenario file or built-in name (exit 0 valid, 2 not)")
    v.add_argument("path", help="a scenario JSON file, or a built-in scenario's name")
    v.set_defaults(func=cmd_validate)

    st = sub.add_parser("study", help="check a study file of serve --study, or export a study's tables")
    stsub = st.add_subparsers(dest="action", required=True, parser_class=_Parser)
    sv = stsub.add_parser("validate", help="check a study file (exit 0 valid, 2 not)")
    sv.add_argument("file", help="the study's YAML file")
    sv.set_defaults(func=cmd_study)
    se = stsub.add_parser("export", help="the tables of a study (participants, rounds, utterances, events, survey)")
    se.add_argument("dir", help="the --transcripts DIR of sar-pz serve --study")
    se.add_argument("--out", required=True, help="directory for the CSV files")
    se.set_defaults(func=cmd_study)

    lv = sub.add_parser("levels", help="list the levels (sar_pz.levels): ids, skills, sizes, map seeds")
    lv.add_argument("--format", choices=("table", "json"), default="table",
                    help="table (default) or json (every field, the seed lists included)")
    lv.set_defaults(func=cmd_levels)

    from sar_pz import datasets, levels

    ds = sub.add_parser("datasets", help="Minari datasets of the levels (the datasets extra)")
    dsub = ds.add_subparsers(dest="action", required=True, parser_class=_Parser)
    dc = dsub.add_parser("create", help="record a level's episodes into a Minari dataset")
    dc.add_argument("--level", required=True, metavar="NAME", help="a level: " + ", ".join(levels.names()))
    dc.add_argument("--size", type=int, required=True, help="its size (sar-pz levels lists them)")
    dc.add_argument("--policy", required=True, choices=datasets.POLICIES,
                    help="expert (sar_pz.expert), medium (the expert, else a random allowed action) or random")
    dc.add_argument("--episodes", type=int, required=True, help="episodes to record (at least 1)")
    dc.add_argument("--out", required=True, metavar="DIR",
                    help="the datasets folder (load them with MINARI_DATASETS_PATH=DIR)")
    dc.add_argument("--seed", type=int, default=0, help="episode k is reset with seed S + k (default: 0)")
    dc.add_argument("--epsilon", type=float, help="medium's chance of a random allowed action (default: 0.25)")
    dc.add_argument("--map-seed", type=_map_seed, default="train", metavar="train|test|INT",
                    help="the maps: a split, drawn per episode from its seed, or one map (default: train)")
    dc.add_argument("--overwrite", action="store_true", help="replace a dataset of the same id in DIR")
    dc.add_argument("--no-progress", action="store_true", help="no progress bars on standard error")
    dc.set_defaults(func=cmd_datasets)

    r = sub.add_parser("report", help="regenerate the docs' results pages from the result files")
    r.add_argument("--results", default="benchmarks/results", help="folder of result JSON files (default: benchmarks/results)")
    r.add_argument("--out", default="docs/results", help="folder of the pages (default: docs/results)")
    r.set_defaults(func=cmd_report)

    x = sub.add_parser("extract", help="ground utterances into map facts (one JSON array per input line)")
    x.add_argument("--scenario", help="built-in name or scenario JSON path whose knowledge base to use (default: paper)")
    x.add_argument("--knowledge", help="a knowledge JSON file (the paper's sar_data.json schema)")
    x.add_argument("--grid", type=int, nargs=2, metavar=("ROWS", "COLS"), help="grid size for --knowledge")
    x.add_argument("--backend", choices=("embedded", "ollama"), default="embedded")
    x.add_argument("--json", action="store_true",
                   help="JSON output, one array of facts per line (the default output is the same)")
    x.add_argument("text", nargs="?", help="one utterance; without it, read standard input line by line")
    x.set_defaults(func=cmd_extract)
    return p


@contextlib.contextmanager
def one_line_warnings() -> Iterator[None]:
    """Warnings printed as ``sar-pz: warning: <message>`` on one line of stderr (not Python's
    format with the source path and line), restored on exit."""
    def show(message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None) -> None:
        try:
            print(f"sar-pz: warning: {' '.join(str(message).split())}", file=file or sys.stderr)
        except (OSError, ValueError):  # stderr closed
            pass

    saved = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = saved


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)
        with one_line_warnings():
            return int(args.func(args) or 0)
    except (UsageError, MissingExtra) as err:
        print(f"sar-pz: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sar-pz: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as err:  # an output path that cannot be written: bad input
        print(f"sar-pz: error: {err.filename or ''}: {err.strerror or err}".replace(": :", ":"), file=sys.stderr)
        return 2
    except Exception as err:  # never a traceback (SAR_PZ_DEBUG=1 shows it)
        debug = os.environ.get("SAR_PZ_DEBUG", "") not in ("", "0")
        if debug:
            traceback.print_exc()
        missing = missing_extra(err)
        if missing is not None:
            print(f"sar-pz: error: {missing}", file=sys.stderr)
            return 2
        print(f"sar-pz: error: {' '.join(str(err).split())[:300] or type(err).__name__}"
              + ("" if debug else " (SAR_PZ_DEBUG=1 shows the traceback)"), file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The ``zerodyn`` command: argument parsing, dispatch and exit codes; the work is
done by the library, and what a command prints (its JSON object and its table) is made
by :mod:`zerodyn.reporting.console`.

Errors are mapped to exit codes by their class (:mod:`zerodyn.errors`): 0 completed,
1 failure, 2 bad input, 3 diverged with ``--fail-on-divergence``, 130 interrupted.
Every error and every :class:`~zerodyn.errors.ZerodynWarning` is one line on stderr
(``ZERODYN_DEBUG=1`` shows the traceback of an unexpected error).

The module is one job, the command line's contract, and longer than a room usually
is (about 840 lines): the sub-parsers with every option and its check, one handler
per command (check the paths, call the library with the progress bar, print, return
the status), and the process around them (the bar on stderr, standard output that
refuses a short write, warnings and errors as one line, the exit status of each
error class).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

from zerodyn.control import CONTROLLERS, controller_names
from zerodyn.control.force_rate import FORCE_RATE_METHODS
from zerodyn.errors import (EXIT_BAD_INPUT, EXIT_COMPLETED, EXIT_DIVERGED, EXIT_FAILURE,
                            EXIT_INTERRUPTED, InputError, ZerodynError, ZerodynWarning)
from zerodyn.files import check_output_file, check_output_folder, dumps
from zerodyn.params import DAMPING_PLACES, ELBOWS, BeamArmError, ParamsError, load_params

__all__ = ["main", "run"]


class _Bar:
    """The command's progress bar: a callback ``bar(done, total, message=None)`` of the
    protocol of :mod:`zerodyn.progress` that draws one tqdm bar on stderr, with the
    message of the running stage after the times.

    The bar appears at the first call made ``delay`` seconds or more after the bar was
    made, so that work done in a blink draws nothing (and does not import tqdm);
    ``ZERODYN_PROGRESS=0`` silences it, and away from a terminal it updates at most
    every 5 s.

    Parameters
    ----------
    desc : str
        What the bar counts ("zero dynamics", "sweep").
    unit : str, optional
        Name of the callee's unit ("case"): the bar then also shows ``done/total unit``.
    delay : float, optional
        Seconds of work before the bar is drawn (0.5).
    """

    def __init__(self, desc: str, *, unit: str | None = None, delay: float = 0.5):
        self._desc, self._unit = desc, unit
        self._delay = delay
        self._start = time.monotonic()
        self._bar = None
        self._message = None

    def __call__(self, done: int, total: int, message: str | None = None) -> None:
        if os.environ.get("ZERODYN_PROGRESS") == "0":
            return                              # silenced: tqdm is not even imported
        if message is not None:
            self._message = message
        if self._bar is None:
            if time.monotonic() - self._start < self._delay:
                return
            from tqdm import tqdm

            counts = f"{{n_fmt}}/{{total_fmt}} {self._unit}s " if self._unit else ""
            self._bar = tqdm(total=total, desc=self._desc, file=sys.stderr,
                             mininterval=0.1 if sys.stderr.isatty() else 5.0,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| " + counts
                             + "{elapsed}<{remaining}{postfix}")
            self._shown = None
        bar = self._bar
        if total != bar.total:
            bar.total = total
        if self._message is not None and self._message != self._shown:
            self._shown = self._message
            bar.set_postfix_str(self._message, refresh=False)
        if done != bar.n:
            bar.update(done - bar.n)

    def close(self) -> None:
        """End the bar (its last state stays on the terminal)."""
        if self._bar is not None:
            self._bar.close()


def _log(done: int, total: int, message: str | None = None) -> None:
    """A progress callback that writes each message as one line on stderr: for the
    steps of a cold build of the compiled model, which happens once and takes a
    while (a warm load reports nothing)."""
    if message is not None:
        print(f"zerodyn: {message}", file=sys.stderr, flush=True)


def _compiled_model(params) -> None:
    """Load (or build, saying so) the compiled kernels of ``params``' arm."""
    from zerodyn.model import load_kernels

    load_kernels(progress=_log, n_links=params.n_links)


def _checked(kind, accept, requirement):
    """An argparse type: parse with ``kind`` and refuse values failing ``accept``."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not (math.isfinite(value) and accept(value)):
            raise argparse.ArgumentTypeError(f"{text!r} must be {requirement}")
        return value

    return parse


_positive = _checked(float, lambda v: v > 0, "a positive number")
_ratio = _checked(float, lambda v: 0.0 <= v < 1.0, "a damping ratio in [0, 1)")
_count = _checked(int, lambda v: v >= 2, "at least 2")


def _add_damping(p: argparse.ArgumentParser, *,
                 sampling: str = "controller sampling period") -> None:
    p.add_argument("--damping", type=_ratio, default=None, metavar="RATIO",
                   help="modal damping ratio of the elastic modes (default: the config's, "
                   "normally 0)")
    p.add_argument("--damping-in", choices=DAMPING_PLACES, default=None,
                   help="damping in the plant only, or also in the flexible controller's "
                   "model (default: the config's, normally plant)")
    p.add_argument("--sampling-period", type=_positive, default=None, metavar="S",
                   help=f"{sampling} (default: the config's, normally 2 ms)")


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE|NAME", help="TOML parameter file, or the name "
                   "of a shipped configuration (zerodyn configs lists them; default: the "
                   "paper's parameters and the documented assumptions)")


def _add_run_options(p: argparse.ArgumentParser, *, divergence: str) -> None:
    p.add_argument("--fail-on-divergence", action="store_true",
                   help=f"exit with status 3 when {divergence} (default: 0, the result "
                   "is written either way)")
    p.add_argument("--allow-large", action="store_true",
                   help="run even when the estimated time or memory is over the limits "
                   "(30 min, 2 GB)")


#: Image formats of ``--plot`` (matplotlib picks the format from the file name).
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _emit(data: dict, as_json: bool, lines) -> None:
    """Print ``data`` as one JSON object, or as the lines ``lines(data)`` of its table
    (:mod:`zerodyn.reporting.console`)."""
    if as_json:
        sys.stdout.write(dumps(data) + "\n")
    else:
        for line in lines(data):
            print(line)


def _cmd_configs(args) -> int:
    from zerodyn.reporting.console import configs_lines, configs_summary

    _emit(configs_summary(), args.json, configs_lines)
    return 0


#: More controller samples than any run is estimated for (refused before estimating).
_MAX_SAMPLES_ESTIMATED = 1e15


def _load_params(config):
    """:func:`~zerodyn.params.load_params`, with a warning for every tip body whose
    effective inertia I_i* = I_i - (N_{i+1} - 1) Im_{i+1} is not positive (the rotor
    of the next motor outweighs it): that link's zero-dynamics pair is then real, one
    pole in the right half-plane (docs: the closed form for n links)."""
    from zerodyn.analysis.closed_form import effective_tip_inertia

    params = load_params(config)
    inertia = effective_tip_inertia(params)
    bad = [i for i in range(params.n_links - 1) if not inertia[i] > 0]
    if bad:
        links = params.links
        terms = "; ".join(
            f"tip body {i + 1}: I{i + 1} - (N{i + 2} - 1) Im{i + 2} = {links[i].I:g} - "
            f"({links[i + 1].N:g} - 1) {links[i + 1].Im:g} = {inertia[i]:.3g} kg m^2"
            for i in bad)
        warnings.warn(f"negative effective inertia ({terms}): the per-link pair "
                      "omega_i^2 = k_i / I_i* of link"
                      f"{'s' if len(bad) > 1 else ''} {', '.join(str(i + 1) for i in bad)} "
                      "is real, an unstable zero dynamics wherever it is a zero-dynamics "
                      "pair (always for 2 links); raise the tip-body inertia or lower the "
                      "next motor's ratio or rotor inertia", ZerodynWarning)
    return params


def _samples(params) -> int:
    n = params.t_end / params.sampling_period
    if not n <= _MAX_SAMPLES_ESTIMATED:
        from zerodyn.errors import SizeLimitError

        raise SizeLimitError(f"t_end / sampling_period = {params.t_end:g} / "
                             f"{params.sampling_period:g} s = {n:.3g} samples: more than "
                             "any run can hold, refused even with --allow-large")
    return int(n) + 1


def _aliasing_line(modes: list[float], period: float, what: str) -> None:
    if modes:
        warnings.warn(f"{what} above the Nyquist frequency pi/T = {math.pi / period:.4g} "
                      f"rad/s of T = {period * 1e3:g} ms: "
                      + ", ".join(f"{w:.4g}" for w in modes) + " rad/s; the sampled "
                      "controller cannot resolve them (aliasing dominates)", ZerodynWarning)


def _beam_params(args):
    """The :class:`~zerodyn.params.BeamParams` of ``--config``, or None for a
    spring-mass arm."""
    from zerodyn.params import BeamParams, load_config

    params = load_config(args.config) if args.config else None
    return params if isinstance(params, BeamParams) else None


def _cmd_beam_model(args, params) -> int:
    from zerodyn.analysis.beam_study import beam_model
    from zerodyn.reporting.beam_report import model_lines

    if args.elbow is not None:
        raise InputError("--elbow chooses the spring-mass arm's initial pose; an arm of "
                         "beam links rests at [task] initial_pose")
    _emit(beam_model(params).to_dict(), args.json, model_lines)
    return 0


def _cmd_model(args) -> int:
    from zerodyn.reporting.console import model_lines, model_summary

    beam = _beam_params(args)
    if beam is not None:
        return _cmd_beam_model(args, beam)
    params = _load_params(args.config)
    if args.elbow is not None:
        params = params.replace(elbow=args.elbow)
    data = model_summary(params, progress=_log)
    _emit(data, args.json, lambda d: model_lines(d, params))
    return 0


def _cmd_outputs(args) -> int:
    from zerodyn.analysis.output_choices import output_choices
    from zerodyn.reporting.console import outputs_lines, outputs_summary

    params = _load_params(args.config)
    if params.n_links < 3:
        raise InputError(f"outputs: the arm has {params.n_links} links; only an arm of "
                         "3 or more links has extra outputs to choose (the tip position "
                         "and the normal force are the 2-link arm's two)")
    _compiled_model(params)
    bar = _Bar("outputs", unit="choice")
    try:
        choices = output_choices(params, points=args.points, progress=bar)
    finally:
        bar.close()
    _emit(outputs_summary(params, choices), args.json, outputs_lines)
    return 0


def _cmd_beam_poles(args, params) -> int:
    from zerodyn.analysis.beam_study import output_poles_at_rest
    from zerodyn.reporting.beam_report import poles_lines

    given = [o for o, v in (("--damping", args.damping), ("--damping-in", args.damping_in),
                            ("--sampling-period", args.sampling_period),
                            ("--points", args.points), ("--plot", args.plot)) if v is not None]
    if given:
        raise InputError(f"{given[0]} applies along the task, which needs the closed loop "
                         "of a beam arm (not built yet); poles of a beam arm are its "
                         "zero-dynamics poles at rest (zerodyn redefine --plot draws its "
                         "zeros against alpha)")
    data = output_poles_at_rest(params, args.output, link=args.link).to_dict()
    _emit(data, args.json, poles_lines)
    return _divergence_status(args, data["verdict"] == "unstable")


def _cmd_poles(args) -> int:
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.preflight import estimate_run
    from zerodyn.reporting.console import poles_lines, poles_summary

    beam = _beam_params(args)
    if beam is not None:
        return _cmd_beam_poles(args, beam)
    if args.output is not None or args.link is not None:
        raise InputError(f"{'--output' if args.output is not None else '--link'} chooses "
                         "the output of an arm of beam links (kind = \"beam\"); the "
                         "spring-mass arm's outputs are its task's (tip position, normal "
                         "force, extra outputs)")
    args.points = 201 if args.points is None else args.points
    params = _load_params(args.config)
    if args.damping is not None:
        params = params.replace(damping_ratio=args.damping)
    if args.sampling_period is not None:
        try:
            params.replace(sampling_period=args.sampling_period)
        except ParamsError as exc:
            raise InputError(f"--sampling-period {args.sampling_period:g}: {exc}; the "
                             "sampled-data poles describe the controller sampling along "
                             "the task, which a period past it never does") from None
    if args.plot:
        check_output_file(args.plot, option="--plot", suffixes=PLOT_SUFFIXES)
    estimate_run(f"poles --points {args.points}", points=args.points,
                 n_links=params.n_links).check(
        allowed=args.allow_large)
    _compiled_model(params)
    bar = _Bar("zero dynamics")
    try:
        study = zero_dynamics_study(params, damping_in=args.damping_in or params.damping_in,
                                    points=args.points,
                                    sampling_period=args.sampling_period, progress=bar)
    finally:
        bar.close()
    data = poles_summary(study)
    T = study.sampling_period
    if args.plot:
        from zerodyn.reporting.figures import save_pole_figure

        save_pole_figure(study, args.plot)
        data["plot"] = args.plot

    _aliasing_line(data["zero_dynamics_modes_above_nyquist_rad_s"], T, "zero-dynamics poles")
    _aliasing_line(data["elastic_modes_above_nyquist_rad_s"], T, "elastic modes")
    _emit(data, args.json, poles_lines)
    return _divergence_status(args, data["verdict"] == "unstable")


def _cmd_redefine(args) -> int:
    from zerodyn.analysis.beam_study import redefine_study

    params = _beam_params(args)
    if params is None:
        raise InputError(f"redefine: config {args.config!r} is a spring-mass arm; the "
                         "redefined outputs theta + alpha w(l)/l are those of beam links "
                         "(kind = \"beam\"; e.g. --config uniform-beam)")
    if args.plot:
        check_output_file(args.plot, option="--plot", suffixes=PLOT_SUFFIXES)
    bar = _Bar("redefine")
    try:
        study = redefine_study(params, link=args.link, points=args.points, progress=bar)
    finally:
        bar.close()
    data = study.to_dict()
    if args.plot:
        from zerodyn.reporting.beam_report import save_redefine_figure

        data["plot"] = save_redefine_figure(study, args.plot)

    from zerodyn.reporting.beam_report import redefine_lines

    _emit(data, args.json, redefine_lines)
    return 0


def _divergence_status(args, diverged: bool) -> int:
    return EXIT_DIVERGED if diverged and args.fail_on_divergence else EXIT_COMPLETED


def _cmd_simulate(args) -> int:
    from zerodyn.preflight import estimate_run
    from zerodyn.reporting.console import simulate_lines, simulate_summary
    from zerodyn.task import simulate_task

    params = _load_params(args.config)
    changes = {}
    if args.damping is not None:
        changes["damping_ratio"] = args.damping
    if args.sampling_period is not None:
        changes["sampling_period"] = args.sampling_period
    if args.t_end is not None:
        changes["t_end"] = args.t_end
    params = params.replace(**changes)
    from zerodyn.control import controller_reads

    reads = controller_reads(args.controller)
    ignored = [flag for flag, key, given in (
        ("--force-rate", "force_rate", args.force_rate != "ideal"),
        ("--damping-in", "damping_in", args.damping_in == "both")) if given and key not in reads]
    if ignored:
        raise InputError(f"{' and '.join(ignored)} would do nothing for the "
                         f"{args.controller} controller (it reads "
                         f"{', '.join(reads) if reads else 'no run options'})")
    if args.csv:
        check_output_file(args.csv, option="--csv")
    if args.plot:
        check_output_file(args.plot, option="--plot", suffixes=PLOT_SUFFIXES)
    estimate_run(f"simulate with {_samples(params)} samples", samples=_samples(params),
                 n_links=params.n_links).check(
        allowed=args.allow_large)
    _compiled_model(params)
    bar = _Bar(f"simulate ({args.controller})")
    try:
        result = simulate_task(params, controller=args.controller,
                               force_rate=args.force_rate,
                               damping_in=args.damping_in or params.damping_in,
                               progress=bar)
    finally:
        bar.close()
    data = simulate_summary(result, params)
    if args.csv:
        from zerodyn.files import atomic_file

        with atomic_file(args.csv) as tmp:
            result.to_pandas().to_csv(tmp, index=False)
        data["csv"] = args.csv
    if args.plot:
        from zerodyn.reporting.figures import save_tracking_figure

        save_tracking_figure(result, args.plot)
        data["plot"] = args.plot

    _aliasing_line(data["elastic_modes_above_nyquist_rad_s"], params.sampling_period,
                   "elastic modes")
    _emit(data, args.json, simulate_lines)
    return _divergence_status(args, not data["completed"])


def _cmd_sweep(args) -> int:
    from zerodyn.studies.grid import parse_vary

    params = _load_params(args.config)
    grid = [parse_vary(text) for text in args.vary]
    check_output_folder(args.out, option="--out")
    _compiled_model(params)
    return run_sweep_command(params, grid, out=args.out, workers=args.workers,
                             scheduler=args.scheduler, points=args.points,
                             simulate=not args.no_simulation, as_json=args.json,
                             allow_large=args.allow_large,
                             fail_on_divergence=args.fail_on_divergence)


def run_sweep_command(params, grid, *, out, workers: int | None,
                      scheduler: str | None, points: int, simulate: bool,
                      as_json: bool, allow_large: bool = False,
                      fail_on_divergence: bool = False) -> int:
    """The ``zerodyn sweep`` command: run, write the table and the plots, report.

    Prints a summary (or, with ``as_json``, one JSON object: ``out_dir``, ``table``,
    ``n_cases``, ``n_ok``, ``n_failed``, ``n_skipped`` (resumed), ``n_computed``,
    ``n_unfinished``, ``verdicts``, ``failed``, ``unfinished``, ``plots``,
    ``stopped`` (why a cluster run stopped, or null), ``n_diverged`` (cases with an
    unstable verdict or a diverged simulation), ``n_warned`` (cases whose record
    holds warnings), ``wall_time_s``, ...), with a progress bar of cases on stderr
    while it runs.

    Returns
    -------
    int
        Exit status (the contract of :mod:`zerodyn.errors`): 0 when every case of the
        grid finished ok; 1 when a case failed or is unfinished (the table holds the
        others; failed cases keep their message; a cluster that lost its scheduler or
        workers leaves the rest unfinished), or the scheduler cannot be reached, or the
        compiled model cannot be built, or another I/O error stopped the sweep, or the
        plots failed; 2 for invalid input (nothing ran, nothing was written); 3 with
        ``fail_on_divergence`` when every case finished and one has an unstable verdict
        or a diverged simulation; 130 when interrupted (finished cases are kept; re-run
        to resume).
    """
    from zerodyn.reporting.console import sweep_lines, sweep_summary
    from zerodyn.studies.backends import describe_error
    from zerodyn.studies.grid import SweepError
    from zerodyn.studies.sweep import run_sweep

    bar = _Bar("sweep", unit="case")
    try:
        try:
            result = run_sweep(params, grid, out=out, workers=workers,
                               scheduler=scheduler, points=points, simulate=simulate,
                               progress=bar, allow_large=allow_large)
        finally:
            bar.close()                      # before any line is printed
    except (SweepError, ParamsError) as exc:
        print(f"zerodyn: invalid sweep: {exc}", file=sys.stderr)
        return exc.exit_code
    except ZerodynError as exc:
        print(f"zerodyn: {exc}", file=sys.stderr)
        return exc.exit_code
    except BaseException as exc:
        if _interrupted(exc):
            print(f"zerodyn: interrupted; finished cases are kept in {out}; re-run the "
                  "same command to resume", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(exc, (OSError, RuntimeError)):
            print(f"zerodyn: sweep stopped: {describe_error(exc)}", file=sys.stderr)
            return EXIT_FAILURE
        raise
    plots, plot_error = [], None
    if result.out is not None:
        try:
            from zerodyn.reporting.sweep_report import save_sweep_plots

            plots = list(save_sweep_plots(result.table, result.axes, result.out,
                                          simulate=result.settings.simulate).values())
        except Exception as exc:
            plot_error = describe_error(exc)
    data = sweep_summary(result, plots, plot_error)
    _emit(data, as_json, sweep_lines)
    if data["stopped"]:
        print(f"zerodyn: sweep stopped: {data['stopped']}; {data['n_unfinished']} cases "
              "unfinished, re-run the same command to resume", file=sys.stderr)
    if data["n_ok"] != data["n_cases"] or plot_error:
        return EXIT_FAILURE
    return EXIT_DIVERGED if fail_on_divergence and data["n_diverged"] else EXIT_COMPLETED


def _cmd_report(args) -> int:
    from zerodyn.preflight import estimate_run
    from zerodyn.reporting.report import build_report

    params = _load_params(args.config)
    check_output_folder(args.out, option="--out")
    estimate_run(f"report --points {args.points}", points=args.points, studies=4,
                 samples=_samples(params), simulations=2,
                 n_links=params.n_links).check(allowed=args.allow_large)
    _compiled_model(params)
    from zerodyn.reporting.report import INCOMPLETE

    bar = _Bar("report")
    kept = os.path.join(args.out, INCOMPLETE)
    try:
        result = build_report(params, args.out, points=args.points, progress=bar)
    except KeyboardInterrupt:
        bar.close()
        print(f"zerodyn: interrupted; the report so far is in {kept} (marked incomplete); "
              f"an earlier report in {args.out} is unchanged", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ZerodynError, OSError) as exc:
        bar.close()
        if not os.path.isdir(kept):
            raise
        code = exc.exit_code if isinstance(exc, ZerodynError) else EXIT_FAILURE
        what = (f"cannot write {exc.filename!r}: {exc.strerror}"
                if isinstance(exc, OSError) and not isinstance(exc, ZerodynError)
                else _one_line(exc))
        print(f"zerodyn: report stopped: {what}; the report so far is in {kept} (marked "
              f"incomplete); an earlier report in {args.out} is unchanged",
              file=sys.stderr)
        return code
    finally:
        bar.close()
    print("\n".join(result.summary_lines()))
    s = result.summary
    nd = s["zero_dynamics_no_damping"]
    if s["errors"]:
        return EXIT_FAILURE
    return _divergence_status(args, (not s["flexible"]["completed"])
                              or nd["verdict"] == "unstable")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and exit 2, bad input)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {_one_line(message)} (see "
                  f"{self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``zerodyn`` command."""
    parser = _Parser(
        prog="zerodyn",
        description="Dynamics, hybrid position/force control and zero-dynamics stability "
                    "analysis of a 2-link flexible manipulator.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("configs", help="the configurations shipped with zerodyn",
                       description="List the shipped configurations, selectable by name "
                       "with --config NAME.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_configs)

    p = sub.add_parser("model", help="the arm model at the initial state (M, K, "
                       "natural frequencies)",
                       description="Print the spring-mass model at the initial state x0; "
                       "for an arm of beam links (kind = \"beam\"), its assumed-mode model "
                       "at the rest pose with the per-link, locked-joint and zero-torque "
                       "frequencies.")
    _add_config(p)
    p.add_argument("--elbow", choices=ELBOWS, default=None,
                   help="elbow of the initial pose, by the sign of θ2 (default: the "
                   "config's, normally negative: elbow above the surface)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("outputs", help="the extra-output choices of an arm of 3 or "
                       "more links: regular along the task?, verdict at rest",
                       description="List every choice of the n - 2 extra outputs "
                       "(theta<i>, body<i>) of an n-link arm with the smallest singular "
                       "value of the decoupling matrix along the task and the "
                       "zero-dynamics verdict at rest; a choice that is singular or "
                       "unreachable is shown with the reason it is refused.")
    _add_config(p)
    p.add_argument("--points", type=_count, default=81, metavar="N",
                   help="times of the check along the task (default 81)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_outputs)

    p = sub.add_parser("poles", help="zero-dynamics poles along the task (Fig. 6), "
                       "transition-matrix growth, sampled-data poles, verdict",
                       description="Linearise the zero dynamics along the precisely "
                       "tracked task (eq 34) and report frozen-time poles, the FTLE of the "
                       "transition matrix, the sampled-data poles and a verdict. For an arm "
                       "of beam links: the zero-dynamics poles at rest of the --output "
                       "chosen, and their verdict (along a task needs the closed loop, not "
                       "built for beam links yet).")
    _add_config(p)
    _add_damping(p, sampling="sampling period for sampled_max_real_part")
    p.add_argument("--points", type=_count, default=None, metavar="N",
                   help="time grid points over the task (default 201)")
    p.add_argument("--output", metavar="joint|tip|alpha=A", default=None,
                   help="for an arm of beam links: the output y = theta + A w(l)/l per "
                   "link (joint: A = 0, tip: A = 1; default the config's [task] output, "
                   "else joint), whose zero-dynamics poles at rest are reported")
    p.add_argument("--link", type=int, default=None, metavar="I",
                   help="with --output: redefine link I's output only (the others stay "
                   "joint angles)")
    p.add_argument("--plot", metavar="FILE.png", help="write the pole map and poles "
                   "against time (.png, .pdf or .svg)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_run_options(p, divergence="the verdict is unstable")
    p.set_defaults(func=_cmd_poles)

    p = sub.add_parser("redefine", help="an arm of beam links: zeros of y = theta + "
                       "alpha w(l)/l against alpha, the critical alpha*, its convergence "
                       "with modes",
                       description="The output-redefinition study of an arm of beam "
                       "links at its rest pose: the zeros of y = theta + alpha w(l)/l for "
                       "alpha in [-1, 1], the largest alpha* up to which no zero lies in "
                       "the right half-plane, how it is lost (zeros that collide or pass "
                       "through infinity) and alpha* with 1 ... modes assumed modes.")
    p.add_argument("--config", metavar="FILE|NAME", required=True, help="an arm of beam "
                   "links (kind = \"beam\"), e.g. uniform-beam or deluca-siciliano")
    p.add_argument("--link", type=int, default=None, metavar="I",
                   help="redefine link I's output only (default: every link's)")
    p.add_argument("--points", type=_count, default=201, metavar="N",
                   help="alpha values of the scan of [-1, 1] (default 201)")
    p.add_argument("--plot", metavar="FILE.png", help="write the zeros against alpha "
                   "(.png, .pdf or .svg)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_redefine)

    p = sub.add_parser("simulate", help="run the task with the nonlinear arm and a "
                       "sampled controller (Fig. 7-10)",
                       description="Simulate the paper's task: the full nonlinear arm "
                       "against the spring-damper environment, the controller sampled "
                       "every T with a zero-order hold.")
    p.add_argument("--controller", choices=controller_names(), default=CONTROLLERS[0],
                   help="the paper's controller, the rigid-manipulator comparison, or "
                   "one registered in this process (zerodyn.control.register_controller)")
    _add_config(p)
    _add_damping(p)
    p.add_argument("--force-rate", choices=FORCE_RATE_METHODS,
                   default=FORCE_RATE_METHODS[0], help="how the flexible controller "
                   "obtains dF/dt "
                   "(default: ideal sensor)")
    p.add_argument("--t-end", type=_positive, default=None, metavar="S",
                   help="duration (default: the task's 4 s)")
    p.add_argument("--plot", metavar="FILE.png", help="write the error plot (.png, .pdf "
                   "or .svg)")
    p.add_argument("--csv", metavar="FILE", help="write the time series")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_run_options(p, divergence="the run diverged")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("sweep", help="parameter study over a grid (poles, verdict, "
                       "tracking errors), in parallel or on a Dask cluster",
                       description="Run the zero-dynamics study and the flexible "
                       "controller's simulation for every point of a parameter grid. "
                       "Results are written as cases finish; re-running the same command "
                       "resumes.")
    p.add_argument("--vary", action="append", required=True, metavar="NAME=START:STOP:COUNT",
                   help="a numeric parameter and its grid (linear; prefix 'log:' to the "
                   "range for a log grid, e.g. Im2=log:1e-5:1e-3:5); repeat for a "
                   "multi-dimensional grid")
    _add_config(p)
    p.add_argument("--out", metavar="DIR", default="sweep-out", help="output folder "
                   "(default sweep-out)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel local workers (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="address of an existing Dask scheduler (tcp://host:port)")
    p.add_argument("--points", type=_count, default=81, metavar="N",
                   help="time grid points of each case's zero-dynamics study (default 81)")
    p.add_argument("--no-simulation", action="store_true",
                   help="skip the closed-loop simulation of each case")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_run_options(p, divergence="a case's verdict is unstable or its simulation "
                     "diverged")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("report", help="the full stability report of one configuration "
                       "(HTML, Markdown, PNG, summary.json)",
                       description="Run the zero-dynamics studies (no damping, damping in "
                       "the plant, in the plant and the controller), the paper's and the "
                       "rigid controller on the task, and write a self-contained report.")
    _add_config(p)
    p.add_argument("--out", metavar="DIR", default="reports/paper",
                   help="output folder (default reports/paper)")
    p.add_argument("--points", type=_count, default=201, metavar="N",
                   help="time grid points of the zero-dynamics studies (default 201)")
    _add_run_options(p, divergence="the paper's controller diverged or the zero dynamics "
                     "(no damping) is unstable")
    p.set_defaults(func=_cmd_report)
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    if issubclass(category, ZerodynWarning):
        text = f"zerodyn: warning: {_one_line(message)}"
        if "tqdm" in sys.modules:            # a line of its own, above any progress bar
            sys.modules["tqdm"].tqdm.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


_default_showwarning = warnings.showwarning


class _StdoutError(Exception):
    """A write to standard output failed (``errno`` of the OSError): the result did
    not reach its reader."""

    def __init__(self, error: OSError):
        super().__init__(error.strerror or str(error))
        self.error = error


class _GuardedStdout:
    """``sys.stdout`` for the length of a command: a failed write or flush (a closed
    pipe, a full disk or a file-size limit behind a redirect) raises
    :class:`_StdoutError`, so that it cannot pass for a written result.

    A stream with a file descriptor is written with :func:`os.write` until every
    byte is taken: Python's buffered writer let a write that the file-size limit cut
    short (4096 of 20918 bytes, then EFBIG) pass without an error."""

    def __init__(self, stream):
        self._stream = stream
        try:
            stream.flush()
            self._fd = stream.fileno()
            self._encoding = stream.encoding or "utf-8"
        except (AttributeError, OSError, ValueError):   # a captured or in-memory stream
            self._fd = None

    def write(self, text):
        try:
            if self._fd is None:
                return self._stream.write(text)
            data = memoryview(text.encode(self._encoding, "replace"))
            while data:
                data = data[os.write(self._fd, data):]
            return len(text)
        except OSError as exc:
            raise _StdoutError(exc) from None

    def flush(self):
        try:
            self._stream.flush()
        except OSError as exc:
            raise _StdoutError(exc) from None

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _check_cache_folder(cache) -> None:
    """Refuse a compiled-model cache folder that cannot exist or be made (bad input,
    exit 2): a file, a path under a file, or a missing folder whose nearest existing
    ancestor cannot be written (under /proc, a read-only file system). An existing
    folder is accepted even when it is read-only (a shared, already built cache)."""
    shown = f"ZERODYN_CACHE_DIR {str(cache)!r}"
    try:
        if cache.exists():
            if not cache.is_dir():
                raise InputError(f"{shown} is a file, not a folder (the compiled-model "
                                 "cache)")
            return
        probe = cache.parent
        while not probe.exists():
            probe = probe.parent
    except OSError as exc:
        raise InputError(f"{shown}: {exc.strerror} (the compiled-model cache)") from None
    if not probe.is_dir():
        raise InputError(f"{shown}: {str(probe)!r} is a file, not a folder (the "
                         "compiled-model cache)")
    try:
        check_output_folder(cache, option="ZERODYN_CACHE_DIR")
    except InputError as exc:
        raise InputError(f"{exc} (the compiled-model cache)") from None


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was raised while handling, a Ctrl-C: an interrupt that
    lands inside an import comes out as the ImportError of the module being imported
    (numpy's "multiarray failed to import"), and it is still the interrupt."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _stdout_failed(exc: _StdoutError) -> int:
    import errno

    if exc.error.errno == errno.EPIPE:
        text = "standard output was closed before the output was written (broken pipe)"
    else:
        text = f"cannot write standard output: {exc}; the output is incomplete"
    print(f"zerodyn: {text}", file=sys.stderr)
    return EXIT_FAILURE


def main(argv=None) -> int:
    """Entry point of the ``zerodyn`` command.

    Parameters
    ----------
    argv : list of str, optional
        The command line without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (see :mod:`zerodyn.errors` for the contract).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from zerodyn.symbolic.codegen import CodegenError, cache_dir

    stdout = sys.stdout
    sys.stdout = _GuardedStdout(stdout)
    try:
        return _run_command(args, cache_dir, CodegenError)
    except _StdoutError as exc:
        return _stdout_failed(exc)
    finally:
        sys.stdout = stdout


def _outputs_hint(args, exc) -> str:
    """The pointer to ``zerodyn outputs`` that ends a refused choice of extra outputs
    (a singular or unreachable one, or one that does not fix a pose) of an arm given
    by ``--config``; empty otherwise (``zerodyn outputs`` itself refers to no other
    command)."""
    from zerodyn.control.outputs import SingularTaskError
    from zerodyn.params import ExtraOutputsError

    config = getattr(args, "config", None)
    if (not isinstance(exc, (SingularTaskError, ExtraOutputsError)) or not config
            or args.command == "outputs"):
        return ""
    return f"; zerodyn outputs --config {config} lists the extra outputs that work"


def _run_command(args, cache_dir, CodegenError) -> int:
    """Run the parsed command with its errors mapped to exit codes (see :func:`main`)."""
    with warnings.catch_warnings():
        warnings.simplefilter("default", ZerodynWarning)
        warnings.showwarning = _show_warning
        try:
            if args.command != "configs":
                _check_cache_folder(cache_dir())
            code = args.func(args)
            sys.stdout.flush()             # a failed write is found here, not at exit
            return code
        except _StdoutError:
            raise
        except BeamArmError as exc:
            print(f"zerodyn: {exc.refusal(args.command)}", file=sys.stderr)
            return exc.exit_code
        except ParamsError as exc:
            print(f"zerodyn: invalid parameters: {_one_line(exc)}{_outputs_hint(args, exc)}",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        except InputError as exc:
            text = _one_line(exc)
            if not math.isfinite(getattr(exc, "sigma_min", 0.0)):
                # no decoupling matrix was formed (the pose was not found): no value
                text = f"{exc.reason} at t = {exc.t:.4g} s"
            print(f"zerodyn: {text}{_outputs_hint(args, exc)}", file=sys.stderr)
            return exc.exit_code
        except CodegenError as exc:      # the compiled model cannot be built or loaded
            print(f"zerodyn: compiled model: {_one_line(exc)}", file=sys.stderr)
            return EXIT_FAILURE
        except ZerodynError as exc:
            print(f"zerodyn: {_one_line(exc)}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            print("zerodyn: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        except OSError as exc:             # a write that failed while the run went on
            where = f" {exc.filename!r}" if exc.filename else ""
            print(f"zerodyn: cannot write{where}: {exc.strerror or _one_line(exc)}",
                  file=sys.stderr)
            return EXIT_FAILURE
        except Exception as exc:
            if _interrupted(exc):
                print("zerodyn: interrupted", file=sys.stderr)
                return EXIT_INTERRUPTED
            if os.environ.get("ZERODYN_DEBUG") == "1":
                raise
            print(f"zerodyn: internal error: {type(exc).__name__}: {_one_line(exc)} "
                  "(ZERODYN_DEBUG=1 shows the traceback)", file=sys.stderr)
            return EXIT_FAILURE


def run() -> None:
    """The ``zerodyn`` program: :func:`main` in a process of its own, exiting with its
    status (the console script and ``python -m zerodyn.cli``).

    What is alive once zerodyn's modules are imported (numpy's and zerodyn's modules,
    classes and functions) lives until the process ends, so it is first moved out of
    the garbage collector's reach (:func:`gc.freeze`): the collector no longer walks it
    during the command and at exit, which is about a seventh of a warm
    ``zerodyn simulate``. :func:`main` itself, called from Python, leaves the collector
    alone.
    """
    import gc

    gc.freeze()
    code = main()
    try:
        sys.stdout.flush()
    except OSError:
        code = code or EXIT_FAILURE
    if code == EXIT_FAILURE and sys.stdout is sys.__stdout__:
        # a closed or full stdout: the exit-time flush of what is left must not print
        # a second error
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
    sys.exit(code)


if __name__ == "__main__":
    run()

"""The ``zerodyn`` command: argument parsing only; the work is done by the library."""

from __future__ import annotations

import argparse
import json
import sys

from zerodyn.params import ELBOWS, ParamsError, load_params

__all__ = ["main"]


def _progress(message: str) -> None:
    print(f"zerodyn: {message}", file=sys.stderr, flush=True)


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML parameter file (default: the "
                   "paper's parameters and the documented assumptions)")


def _emit(data: dict, as_json: bool, table) -> None:
    if as_json:
        json.dump(data, sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write("\n")
    else:
        table(data)


def _cmd_model(args) -> int:
    from zerodyn.model import ArmModel

    params = load_params(args.config)
    if args.elbow is not None:
        params = params.replace(elbow=args.elbow)
    arm = ArmModel(params, progress=_progress)
    x0 = arm.x0
    omega, _ = arm.locked_modes()
    data = {
        "parameters": params.to_dict(),
        "assumed_parameters": [r["name"] for r in params.describe() if r["assumed"]],
        "state_names": ["theta1", "theta2", "delta1", "delta2", "phi1", "phi2"],
        "x0": x0.tolist(),
        "elbow_position_m": arm.elbow_position(x0).tolist(),
        "tip_position_m": arm.tip_position(x0).tolist(),
        "mass_matrix": arm.mass_matrix(x0).tolist(),
        "stiffness_matrix": arm.K.tolist(),
        "natural_frequencies_rad_s": sorted(omega.tolist()),
    }

    def table(d):
        print("zerodyn model: 2-link flexible arm (spring-mass model, eq 7)")
        print(f"  stiffness model : {params.stiffness_model}")
        print(f"  elbow           : {params.elbow}")
        print("  x0 [θ1 θ2 δ1 δ2 φ1 φ2] = " + " ".join(f"{v:+.6f}" for v in d["x0"]))
        print("  tip r2(x0)      = ({:.6f}, {:.6f}) m".format(*d["tip_position_m"]))
        print("  elbow r1(x0)    = ({:.6f}, {:.6f}) m".format(*d["elbow_position_m"]))
        print("  natural frequencies, joints locked (rad/s): "
              + ", ".join(f"{w:.3f}" for w in d["natural_frequencies_rad_s"]))
        for title, key in (("M(x0)", "mass_matrix"), ("K", "stiffness_matrix")):
            print(f"  {title}:")
            for row in d[key]:
                print("    " + " ".join(f"{v:11.4e}" for v in row))
        print("  parameters (* assumed, not in the paper):")
        for r in params.describe():
            mark = "*" if r["assumed"] else " "
            print(f"   {mark} {r['name']:16s} = {getattr(params, r['name'])!s:>10} {r['unit']}")

    _emit(data, args.json, table)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``zerodyn`` command."""
    parser = argparse.ArgumentParser(
        prog="zerodyn",
        description="Dynamics, hybrid position/force control and zero-dynamics stability "
                    "analysis of a 2-link flexible manipulator.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("model", help="the arm model at the initial state (M, K, "
                       "natural frequencies)",
                       description="Print the spring-mass model at the initial state x0.")
    _add_config(p)
    p.add_argument("--elbow", choices=ELBOWS, default=None,
                   help="elbow of the initial pose, by the sign of θ2 (default: the "
                   "config's, normally negative: elbow above the surface)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_model)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``zerodyn`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ParamsError as exc:
        print(f"zerodyn: invalid parameters: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

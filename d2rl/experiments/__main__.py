"""``python -m d2rl.experiments sizes <artifact> --profile <name>``: the per-variant widths and trunk parameter
counts of an artifact's profile (d2rl.experiments.sizing), the lines `d2rl-sweep reproduce --dry-run` prints."""

from __future__ import annotations

import argparse
import sys

from d2rl.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    from d2rl import experiments
    from d2rl.experiments.sizing import sizes

    ap = argparse.ArgumentParser(prog="python -m d2rl.experiments", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("sizes", help="the widths and trunk parameters per seed of each trial of a profile")
    sp.add_argument("artifact", help="e.g. modern")
    sp.add_argument("--profile", required=True, help=f"one of {', '.join(experiments.PROFILES)}")
    sp.add_argument("--experiments-dir", default=None, help="a folder of <artifact>.yaml (default: experiments/)")
    a = ap.parse_args(argv)
    try:
        art = experiments.load(a.artifact, a.experiments_dir)
        lines = sizes(art.for_profile(a.profile), a.profile)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines) if lines else f"{a.artifact} [{a.profile}]: the profile's width for every variant "
                                         "(no match_params or variant_widths declared)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`python -m auvms_sim.wire.bag BAG...`: what a bag holds, like `ros2 bag info`."""
from __future__ import annotations

import sys

from auvms_sim.wire.bag.definitions import BagError
from auvms_sim.wire.bag.reader import read_recoverable


def main(argv=None) -> int:
    """`python -m auvms_sim.wire.bag BAG...`: print what a bag holds (like `ros2 bag info`)."""
    import argparse
    parser = argparse.ArgumentParser(prog='python -m auvms_sim.wire.bag', description=main.__doc__)
    parser.add_argument('bags', nargs='+', metavar='BAG', help='.mcap file or rosbag2 directory')
    args = parser.parse_args(argv)
    rc = 0
    for path in args.bags:
        try:
            reader = read_recoverable(path)
        except BagError as exc:
            print(f'error: {exc}', file=sys.stderr)
            rc = 2
            continue
        print(reader.describe())
        if reader.error:
            rc = 1
    return rc

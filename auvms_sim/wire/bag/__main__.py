"""`python -m auvms_sim.wire.bag BAG...`: print what a bag holds (like `ros2 bag info`)."""
import sys

from auvms_sim.wire.bag.info import main

if __name__ == '__main__':
    sys.exit(main())

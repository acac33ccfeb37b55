"""The `predictor` executable (`ros2 run sogmp_ros predictor`)."""
import sys


def main(argv=None) -> int:
    print("sogmp_ros predictor: not implemented yet in this version", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

"""``python -m icetank …`` (and the ``icetank`` script pip installs): the command line, from the
same library as the Rust binary."""

import sys

from . import _native


def main() -> None:
    sys.exit(_native.cli(["icetank", *sys.argv[1:]]))


if __name__ == "__main__":
    main()

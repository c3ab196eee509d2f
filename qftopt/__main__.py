"""``python -m qftopt``: the same command line as ``qftopt`` (:func:`qftopt.cli.main`)."""
from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())

"""``python -m labqc.cli``: the same command line as the ``labqc`` console script."""

from labqc.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    main()

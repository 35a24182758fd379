"""``python -m predictor.evaluate``: runs :func:`predictor.evaluation.cli.main` (Table 1 and
the online protocol; ``--help`` lists the flags)."""

from predictor.evaluation.cli import main

if __name__ == "__main__":
    main()

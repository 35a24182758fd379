"""``python -m predictor.train``: runs :func:`predictor.training.train.main` (training on one
ETH/UCY split; ``--help`` lists the flags)."""

from predictor.training.train import main

if __name__ == "__main__":
    main()

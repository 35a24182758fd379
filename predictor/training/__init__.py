"""Training the Social-Implicit forecaster and choosing its corrections (not used at env step
time: :mod:`predictor.inference` never imports this package).

* :mod:`predictor.training.data`: augmentations of the 8+12 windows;
* :mod:`predictor.training.losses`: the Social-Loss;
* :mod:`predictor.training.checkpoint`: writing weights files and their JSON meta;
* :mod:`predictor.training.train`: the training run (``python -m predictor.train``);
* :mod:`predictor.training.calibrate`: the corrections chosen on validation
  (``python -m predictor.training.calibrate``).
"""

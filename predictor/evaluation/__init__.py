"""Evaluating forecasters on the ETH/UCY test parts (not used at env step time).

* :mod:`predictor.evaluation.table1`: the paper's Table 1 (full-history 8+12 windows);
* :mod:`predictor.evaluation.online`: the online protocol (every annotation step, the env's
  padding, binned by observed frames);
* :mod:`predictor.evaluation.online_report`: its tables and plot;
* :mod:`predictor.evaluation.budget`: the sampling budget both protocols share (numbers of
  samples, seed) and its CLI flags;
* :mod:`predictor.evaluation.cli`: ``python -m predictor.evaluate``.
"""

"""Where the predictions are unsure, and how well that points at their errors.

``signals``: the per-cell uncertainty signals by name (``paper``, ``predictive``, ``stream``,
``samples``, ``oracle``), each folding the stream of predicted maps into a belief and an
uncertainty in bits.  ``scores``: how well a signal ranks the cells the prediction gets wrong
(AUROC, average precision) and how calibrated the predicted probability is (ECE, reliability
bins).  Stands on :mod:`genexplore.world`; knows no predictor family.
"""

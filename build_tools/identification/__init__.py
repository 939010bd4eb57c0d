r"""Fitting force -> pressure hysteresis models (PI, RBF-PI, dRNN-PI) to bench data: Experiment 1.

The models are those of :mod:`fmu_src.controller.hysteresis` (docs/identification.md). This
package records the load-cell bench and identifies them; its modules, each importing only
those above it:

* ``recording``: the bench records (the excitation signals, the CSV files);
* ``data``: the checks of a force/pressure record;
* ``evaluators``: numpy batch evaluators that reproduce the models' step-by-step
  updates bit for bit, and the RMSE of Experiment 1;
* ``least_squares``: the ridge and offset-form regressions;
* ``scores``: the speed-balanced validation score, and how far a record covers another
  (:func:`~build_tools.identification.scores.coverage`);
* ``training_record``: the training record prepared for fitting (thresholds, the
  interleaved validation folds, the dRNN-PI's constructed hidden layer, the RBF-PI's and
  dRNN-PI's regression);
* ``fitters``: the three fitters with fixed settings and
  :func:`~build_tools.identification.fitters.fit_model`;
* ``search``: the search that chooses each model's settings from the data, and its regret
  (:func:`~build_tools.identification.search.search_model`);
* ``table1``: :func:`~build_tools.identification.table1.table1`, which records the
  bench, fits on the training excitation and reports on the two held-out paper cases.

Conventions shared by every function here
-----------------------------------------
* Input ``force``: cylinder force [N]; output ``pressure``: valve pressure [bar];
  both sampled at ``sample_period`` [s] (1 ms on the bench).
* Every model starts from the documented initial state of
  :mod:`fmu_src.controller.hysteresis`: ``model.reset(force[0])``, the input resting at its
  first value forever (play outputs at ``force[0]``, rate 0, dRNN hidden state at
  its rest fixed point).
* The first :data:`~build_tools.identification.data.SKIP` = 0.5 s of a record are left out of every RMSE and of
  every fit, so the start from that assumed rest does not count.

Fitters are pure: arrays in, a :class:`~build_tools.identification.fitters.FitResult` out. They raise
:class:`~build_tools.errors.DataError` on unusable data and :class:`~build_tools.errors.IdentificationError` when the
fit itself fails.
"""

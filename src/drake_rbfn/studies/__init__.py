"""Studies built on simulations: the paper's reproduction, the controller comparison, the
RBFN analysis, the plants' PD demo, parameter sweeps and gain tuning.

* :mod:`.reproduce` - the paper's six cases, table and figures (``drake-rbfn reproduce``);
* :mod:`.compare` - every controller on the same scenarios (``drake-rbfn compare``);
* :mod:`.analysis` - what the networks did;
* :mod:`.demo` - PD-driven motion of a plant (``drake-rbfn demo``);
* :mod:`.sweep` - parameter sweeps on processes or Dask (``drake-rbfn sweep``);
* :mod:`.tune` - equal-budget gain tuning on Optuna, its trials on the sweep's executors
  (``drake-rbfn tune``);
* :mod:`.robust` - a tuning spec's conditions, their aggregate and its held-out points;
* :mod:`.estimation` - the velocity estimators side by side on one closed-loop run;
* :mod:`.mechanism_check` - a scenario's short run on both plants for ``drake-rbfn mechanism
  check --scenario``.

May import: :mod:`drake_rbfn.viz`, the pipeline (``scenario``, ``plants``, ``diagram``,
``simulate``, ``metrics``), :mod:`drake_rbfn.systems` and :mod:`drake_rbfn.mechanisms`.
"""

"""``letvic benchmark``: the paper's experiments (Tables I-III, cost, Fig. 6) as one cached suite.

Modules, one idea each:

- :mod:`~letvic.suite.config`: the typed suite configuration and model entry (``SuiteConfig``, ``ModelEntry``).
- :mod:`~letvic.suite.models`: the plain list of models the suite knows (``model_entries``).
- :mod:`~letvic.suite.cache`: stage keys (hashes of what determines a stage's output) and the stage log.
- :mod:`~letvic.suite.datasets`: the datasets (simulated or given) and the GT identity check.
- :mod:`~letvic.suite.training`: a model's checkpoint: found, or trained (resumably) under the budget.
- :mod:`~letvic.suite.tracking`: track one model at one latency on one dataset (results files).
- :mod:`~letvic.suite.evaluation`: evaluate a tracked run (nuScenes protocol) into a result row.
- :mod:`~letvic.suite.rows`: result / cost row dataclasses and the table arithmetic (recovered share).
- :mod:`~letvic.suite.cost`: parameters, MACs, ms per frame, peak memory, bytes sent per frame.
- :mod:`~letvic.suite.plots`, :mod:`~letvic.suite.visual`, :mod:`~letvic.suite.tables`: the outputs.
- :mod:`~letvic.suite.bandwidth`: the message codec's bandwidth table (``--bandwidth``).
- :mod:`~letvic.suite.runner`: ``run_benchmark(cfg)``, the whole suite.
"""

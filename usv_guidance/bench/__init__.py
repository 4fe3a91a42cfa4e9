"""Benchmarks of usv-guidance: planning quality, speed, closed loop and parameter sensitivity.

``usv-guidance bench`` runs them and writes ``docs/benchmarks.md`` (see ``report``); ``parts``
lists the parts. Each part's module runs it and defines its result type (``results``): its goals,
each with the reason for a miss, and its section of the report. Each module is usable on its
own: ``optimal`` (the visibility-graph shortest path), ``quality`` (planners over the suites of
``usv_guidance.bench.suites``), ``speed``, ``closed_loop``, ``sweep``.
"""

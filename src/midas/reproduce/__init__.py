"""The paper's section 4 and appendix D from one command (``midas reproduce``): jobs, cached and
retried, in a process pool or on Ray (:mod:`~midas.reproduce.jobs`, :mod:`~midas.reproduce.
cache`); the job functions (:mod:`~midas.reproduce.tasks`); the planners of the experiments
(:mod:`~midas.reproduce.policies`); the experiments' settings and their jobs by typed key
(:mod:`~midas.reproduce.protocol`); one module per experiment, its blocks of the run jobs, its
own jobs, its assembly, its tables and its figures (:mod:`~midas.reproduce.sections`), from the shared rows
(:mod:`~midas.reproduce.rows`) and computations (:mod:`~midas.reproduce.experiments`); the plan
of jobs and the assembly of their results (:mod:`~midas.reproduce.pipeline`); the claims and
their verdicts (:mod:`~midas.reproduce.claims`, :mod:`~midas.reproduce.verdicts`); the report
(:mod:`~midas.reproduce.report`, the shared table cells :mod:`~midas.reproduce.table` and
plotting :mod:`~midas.reproduce.figures`)."""

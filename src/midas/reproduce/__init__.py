"""The paper's section 4 and appendix D from one command (``midas reproduce``): jobs, cached and
retried, in a process pool or on Ray (:mod:`~midas.reproduce.jobs`); the job functions
(:mod:`~midas.reproduce.tasks`); the experiments' computations (:mod:`~midas.reproduce.
experiments`); the plan of jobs and the assembly of their results (:mod:`~midas.reproduce.
pipeline`); the report (:mod:`~midas.reproduce.report`)."""

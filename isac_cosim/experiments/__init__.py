"""Experiments over many runs (the application layer; nothing below it imports this package).

* ``evaluate``: every policy on the same seeds, paired differences and 95 % CIs (``isac-cosim evaluate``: a sweep
  without axes, on the executor);
* ``sweep``: sweep files (YAML grids of runs) validated against the config schema and expanded into points;
* ``point``: one point as a normal run, in a child process or a Ray worker;
* ``backends``: where points run (local child processes, or Ray tasks: the ``distributed`` extra);
* ``executor``: run points (a sweep's or an evaluation's), resume them, record each point as it finishes and go on
  past failed ones; a sweep's tables after each;
* ``results``: point files and ``results.parquet`` / ``results.csv``;
* ``figures``: figures of sweep results and of training learning curves (``isac-cosim figures``);
* ``compare``: paired relative change of one policy against another (the results page's claims);
* ``reproduce``: the paper's sweeps, figures, claims table and results page (``isac-cosim reproduce``);
* ``stats``: mean and Student-t 95 % CI; ``labels``: axis labels with units; ``cli``: the commands.
"""

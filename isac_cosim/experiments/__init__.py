"""Experiments over many runs (the application layer; nothing below it imports this package).

* ``evaluate``: every policy on the same seeds, paired differences and 95 % CIs (``isac-cosim evaluate``);
* ``sweep``: sweep files (YAML grids of runs) validated against the config schema and expanded into points;
* ``point``: one point as a normal run, in a child process or a Ray worker;
* ``backends``: where points run (local child processes, or Ray tasks: the ``distributed`` extra);
* ``executor``: run a sweep, resume it, record each point and the results tables as it finishes;
* ``results``: point files and ``results.parquet`` / ``results.csv``;
* ``figures``: figures of sweep results and of training learning curves (``isac-cosim figures``);
* ``compare``: paired relative change of one policy against another (the results page's claims);
* ``stats``: mean and Student-t 95 % CI; ``labels``: axis labels with units; ``cli``: the commands.
"""

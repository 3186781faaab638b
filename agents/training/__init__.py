"""``isac-cosim train``: the two-time-scale MADDPG training loop (``trainer``), its environment pool
(``envpool``), learning curves (``curves``) and command line (``cli``)."""

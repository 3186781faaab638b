"""isac-cosim: co-simulation of SUMO traffic, cell-free ISAC radio and multi-agent RL for safety-aware V2X."""

__version__ = "0.1.0"

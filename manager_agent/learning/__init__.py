"""How the manager learns from what it received: its episodic reward (``reward``), how that
reaches its decisions (``credit``), the optimiser steps (``optim``), checkpoints and logs."""

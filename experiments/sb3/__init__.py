"""Stable-Baselines3 managers trained on ``gym_env.ManagerEnv``: the algorithm's settings and
run folder (``training``), the validation evaluations during training (``callbacks``) and the
paired evaluation after it (``evaluation``). The command is ``experiments.train_sb3``.
Needs the ``gym`` and ``sb3`` extras, imported only when training or evaluating."""

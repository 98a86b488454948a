"""The grasp-motion study (``grasplog study``): the abort paper's next step, a search over
the grasp state machine's motion parameters, each trial a recorded session judged by the
replay protocol (Section V), with Optuna's sampler, pruner and RDB storage."""

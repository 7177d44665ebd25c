"""``stance tune``: an Optuna search over a walk's keys, for speed and balance margin on
perturbed robots, under the constraints that make a walk usable on the robot (no fall, no
stumble, within the actuators' limits, playable by ``stance robot play`` at speed 1). The
data flow: :mod:`~stance.tune.space` (what is searched, on which robots) ->
:mod:`~stance.tune.trial` (one trial's walks and its row) -> :mod:`~stance.tune.study` (the
study, its waves of trials on the sweep's executors, the table) ->
:mod:`~stance.tune.report` (the front, the best walk's scenario file); the command line in
:mod:`~stance.tune.cli`."""

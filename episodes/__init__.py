"""The episode layer, below collect, learn and evaluate: the scene and what is seen of it
(``scene``), policies by name (``policies``), one episode of each task (``tasks``) and the
Gymnasium and dm_env environments (``environments``)."""

"""The runtimes: the task stepped in CPU MuJoCo (:mod:`.cpu_env`, Gymnasium) and in MJX
(:mod:`.mjx_env`, with the batch :mod:`.mjx_batch` and its Gymnasium :mod:`.mjx_vector` and SB3
:mod:`.sb3_vec_env` adapters). They read state, step physics and call the task: nothing else."""

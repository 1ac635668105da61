"""First preload of the workers' forkserver: ignore Ctrl-C before the slow imports start.

:class:`campaigns.executors.ProcessExecutor` starts the forkserver with SIGINT blocked (the
mask is inherited across ``exec``), so a Ctrl-C that reaches the whole process group waits
until this import ignores it: the forkserver never prints a traceback of its preload. The
runner stops the pool; workers, forked from here, ignore SIGINT too.
"""

import signal

__all__: list[str] = []  # imported for its effect only

signal.signal(signal.SIGINT, signal.SIG_IGN)  # discards a press pending since the start
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

"""What the tests share: waiting, processes, and the scripted peers and fake networks they fly.

- ``wait``: ``eventually`` / ``eventually_async``, the one wait (a predicate and a deadline);
- ``procs``: starting a child program on a port nobody else can take, and stopping it (``stop``);
- ``fast_set``: the guard that keeps ``-m "not e2e"`` free of processes and sockets.
"""

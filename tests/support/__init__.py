"""What the tests share (imported as ``tests.support.NAME``; none of these is a test module).

- ``wait``: ``eventually`` / ``eventually_async``, the one wait (a predicate and a deadline), and
  ``wait_phase`` (the same on a scripted world's simulated clock);
- ``tui``: ``next_frame`` / ``until`` for Textual pilot tests (the app's 10 Hz refresh);
- ``procs``: child programs on ports nobody else can take (``Child``, ``start``, ``run``,
  ``on_a_free_port``) and the one ``stop``;
- ``fast_set``: the guard that keeps ``-m "not e2e"`` free of processes and sockets;
- ``scripted_peer``, ``mission_peer``, ``fake_net``, ``wire``: scripted MAVLink vehicles, a
  clock-driven fake network and byte-level helpers for the gcs tests;
- ``vsim_wire``: the vehicle tests' in-process Sim, scripted GCS and UDP client.
"""

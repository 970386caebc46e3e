"""The ground station's process shell: the asyncio station loop, UDP/TCP/serial transports,
the .tlog writer and the spawned vehicle_sim processes."""

"""The zenoh fleet bus: ``schema`` (key space and payloads, pure), ``node`` (the station's
publisher/queryables and the client), ``bridge`` (between the station and the bus)."""

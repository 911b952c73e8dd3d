"""Recording and replay: runs kept as MCAP files of the raw msgpack payloads."""

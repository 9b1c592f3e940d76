"""The run engine in a process of its own: `rig serve`'s runs execute here, its API process asks over a wire.

host.py is the engine process, client.py the API process's side of it, wire.py the JSON lines between them.
"""

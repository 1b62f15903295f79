"""A policy over the network: ``dpkit serve`` (:mod:`dpkit.serve.server`) puts a checkpoint
behind a ZeroMQ socket, :class:`dpkit.serve.remote.RemotePolicy` uses it like a local
policy (``dpkit eval --remote``); the wire format is :mod:`dpkit.serve.protocol`
(docs/policy-server.md)."""

"""The interface layer: topic contract, message codecs, QoS, sim time, executor and node plumbing."""

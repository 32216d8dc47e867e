"""Stand-ins for the five mocap nodes, for testing mocap_graph before (or besides) the real ones.

Run with ``PYTHONPATH=test mocap_graph --node-package fake_nodes --config-dir
test/fake_nodes/config``. They form the same chain as the real graph with the real topic
names and types, carrying the capture stamp, but compute nothing.
"""

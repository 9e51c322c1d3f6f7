"""Studies end to end: scenario sets through the node graph, reports, tuning, delay robustness.

``wadc.study`` sits above ``wadc.grid``, ``wadc.design`` and ``wadc_ros`` and may use all three.
"""

"""Analysis of a design: observer gains, poles and peaking, linearization, sampling-rate limits."""

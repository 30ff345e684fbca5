"""What the follower, the motor bridge and the operator station share: parameter checks,
the master watch, rate-limited logs, the diagnostics helper, the e-stop topic and the
speed limits. It imports none of them."""

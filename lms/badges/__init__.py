"""Open Badges 3.0: each certificate as a signed OpenBadgeCredential that verifies without SOE."""

"""xAPI 1.0.3: statements for verified attempts and certificates, delivered to a learning record store."""

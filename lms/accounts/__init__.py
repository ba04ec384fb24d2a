"""Accounts: organisations, users, roles and memberships."""

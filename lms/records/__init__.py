"""Training records: the company admin's records page and the exports of certification records."""
